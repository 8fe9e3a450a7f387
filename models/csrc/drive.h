/* A simulated CiA 402 drive's SYNC in cyclic synchronous torque, in one call.
 *
 * The drive twin (gateway/drives/sim_drive.py) keeps its state machine, SDO server,
 * NMT and PDO mapping in Python. When every axis is OPERATION ENABLED in CST (the
 * steady state of a real-time run) a SYNC is only arithmetic and I/O: the torque
 * setpoint plus its offset clipped to the limits, the plant advanced by the period,
 * the actual values sampled into counts, and the synchronous TPDOs due at this SYNC
 * packed and sent. acs_drive_sync does all of it without touching Python objects, so
 * the frames leave the twin within microseconds of the SYNC instead of after about a
 * hundred microseconds of interpreter work; the Python path stays for every other
 * state and is the reference the tests compare these frames with, bit for bit.
 *
 * Units: torque N·m or N, positions rad or m, velocities rad/s or m/s; scales are
 * counts (or per mille) per unit. Arrays are (ACS_DRIVE_AXES,) unless said otherwise.
 */
#ifndef ACS_DRIVE_H
#define ACS_DRIVE_H

#include "plant.h"

#define ACS_DRIVE_AXES 6
#define ACS_DRIVE_MAX_PDO 16   /* TPDOs of all axes the struct holds */
#define ACS_DRIVE_MAX_FIELDS 8 /* mapped objects per PDO (CiA 301: up to 64 bits) */
#define ACS_DRIVE_ABI 1        /* bumped when a struct below changes */

/* What a mapped TPDO field carries (sim_drive.py's getters of the same objects). */
#define ACS_DRIVE_POSITION 1   /* 0x6064 position actual value, rint(q·pos_scale) */
#define ACS_DRIVE_VELOCITY 2   /* 0x606C velocity actual value, rint(qd·pos_scale) */
#define ACS_DRIVE_TORQUE 3     /* 0x6077 torque actual value, rint(tau·torque_scale),
                                  limited to ±32767 as the object's range */
#define ACS_DRIVE_STATUSWORD 4 /* 0x6041, from statusword[] */
#define ACS_DRIVE_MODE 5       /* 0x6061 modes of operation display, from mode[] */

/* Return codes of acs_drive_sync. */
#define ACS_DRIVE_OK 0
#define ACS_DRIVE_PLANT_FAILED 1 /* acs_plant_period returned non-zero */
#define ACS_DRIVE_RANGE 2        /* a value does not fit its field: nothing was sent */
#define ACS_DRIVE_SEND_FAILED 3  /* sendmmsg failed: *sent frames went out, errno kept */
#define ACS_DRIVE_BAD_ARGS 4     /* periods < 1, or a field or PDO count out of range */
#define ACS_DRIVE_NOT_FINITE 5   /* a torque is not finite: nothing was written */

typedef struct acs_drive_pdo {
    unsigned char *data;        /* the frame's payload buffer (len bytes), written here */
    unsigned char *datagram;    /* the frame as sent on the socket (NULL: not sent by C) */
    int datagram_len;           /* bytes */
    int data_offset;            /* where the payload sits in datagram */
    int len;                    /* payload bytes (sum of the fields') */
    int trans_type;             /* synchronous 1..240: due when sync_count % it == 0 */
    int n_fields;
    int kind[ACS_DRIVE_MAX_FIELDS];   /* ACS_DRIVE_POSITION ... */
    int axis[ACS_DRIVE_MAX_FIELDS];   /* 0-based */
    int bytes[ACS_DRIVE_MAX_FIELDS];  /* 1, 2 or 4, little-endian */
    int sign[ACS_DRIVE_MAX_FIELDS];   /* 1: a signed integer type */
} acs_drive_pdo;

typedef struct acs_drive {
    acs_plant plant;             /* tau points at tau below; n is set per call */
    int inner_steps;             /* plant steps per SYNC period */
    const double *target_torque; /* setpoint, from the RPDOs */
    const double *torque_offset;
    const double *max_torque;    /* 0x6072 in N·m or N */
    const double *tau_limit;     /* the robot's torque limit */
    double *tau;                 /* out: the torque applied over the period */
    double *tau_copy;            /* out, if not NULL: the same (the plant's own record) */
    const double *pos_scale;     /* counts per rad or m */
    const double *torque_scale;  /* per mille per N·m or N */
    const int *statusword;
    const int *mode;
    long long *pos;              /* out: the sampled counts (sim_drive's pos_counts) */
    long long *vel;
    long long *torque;           /* out: per mille (torque_pm) */
    int fd;                      /* datagram socket, or -1: the caller sends */
    const void *dest;            /* struct sockaddr of the group */
    int dest_len;
    int send_errno;              /* out: errno of a failed sendmmsg, else 0 */
    int n_pdo;
    acs_drive_pdo pdo[ACS_DRIVE_MAX_PDO];
} acs_drive;

int acs_drive_abi(void);

/* sizeof(acs_drive) and sizeof(acs_drive_pdo), for the binding's layout check. */
void acs_drive_layout(long *out);

/* One SYNC: tau = clip(target + offset, ±min(max_torque, tau_limit)); the plant advanced
 * by periods·inner_steps steps; the samples; then each PDO due at sync_count packed into
 * its data (and datagram) and, if fd >= 0 and it has a datagram, sent with one sendmmsg.
 * *sent: the PDOs sent (fd >= 0) or due (fd < 0: the caller sends them; *due_mask has
 * bit i set for pdo[i]). */
int acs_drive_sync(acs_drive *d, long long sync_count, int periods, int *sent,
                   unsigned int *due_mask);

#endif
