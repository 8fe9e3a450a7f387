/* A simulated CiA 402 drive's SYNC in CST, in one call: see drive.h. */
#define _GNU_SOURCE /* sendmmsg */
#include "drive.h"

#include <errno.h>
#include <math.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/uio.h>

int acs_drive_abi(void) { return ACS_DRIVE_ABI; }

void acs_drive_layout(long *out)
{
    out[0] = (long)sizeof(acs_drive);
    out[1] = (long)sizeof(acs_drive_pdo);
}

/* rint(v) as an integer if it is finite and fits a field of `bytes` bytes. */
static int to_field(double v, int bytes, int sign, long long *out)
{
    double lo, hi;
    if (!isfinite(v)) return 0;
    v = rint(v); /* round half to even, as numpy.rint */
    if (sign) {
        hi = ldexp(1.0, 8 * bytes - 1) - 1.0;
        lo = -hi - 1.0;
    } else {
        hi = ldexp(1.0, 8 * bytes) - 1.0;
        lo = 0.0;
    }
    if (v < lo || v > hi) return 0;
    *out = (long long)v;
    return 1;
}

static void put_le(unsigned char *p, long long v, int bytes)
{
    unsigned long long u = (unsigned long long)v; /* two's complement, as struct.pack */
    int i;
    for (i = 0; i < bytes; ++i) p[i] = (unsigned char)(u >> (8 * i));
}

int acs_drive_sync(acs_drive *d, long long sync_count, int periods, int *sent,
                   unsigned int *due_mask)
{
    struct mmsghdr msgs[ACS_DRIVE_MAX_PDO];
    struct iovec iov[ACS_DRIVE_MAX_PDO];
    long long values[ACS_DRIVE_MAX_PDO][ACS_DRIVE_MAX_FIELDS];
    double tau[ACS_DRIVE_AXES];
    unsigned int due = 0;
    int i, f, n_send = 0, rc;

    *sent = 0;
    *due_mask = 0;
    if (periods < 1 || d->inner_steps < 1 || d->n_pdo < 0 || d->n_pdo > ACS_DRIVE_MAX_PDO)
        return ACS_DRIVE_BAD_ARGS;
    for (i = 0; i < ACS_DRIVE_AXES; ++i) {
        double limit = d->max_torque[i] < d->tau_limit[i] ? d->max_torque[i] : d->tau_limit[i];
        double t = d->target_torque[i] + d->torque_offset[i];
        /* numpy.clip(t, -limit, limit) = minimum(maximum(t, -limit), limit) */
        if (t < -limit) t = -limit;
        if (t > limit) t = limit;
        if (!isfinite(t)) return ACS_DRIVE_NOT_FINITE; /* before anything is written */
        tau[i] = t;
    }
    memcpy(d->tau, tau, sizeof tau);
    if (d->tau_copy != NULL) memcpy(d->tau_copy, tau, sizeof tau);
    d->plant.tau = d->tau;
    d->plant.n = periods * d->inner_steps;
    if (acs_plant_period(&d->plant) != 0) return ACS_DRIVE_PLANT_FAILED;
    for (i = 0; i < ACS_DRIVE_AXES; ++i) {
        /* the samples the Python getters serve (int64, as numpy's astype): a value that
         * is not finite or does not fit 64 bits is caught below, by the field it fills */
        double p = rint(d->plant.x[i] * d->pos_scale[i]);
        double v = rint(d->plant.x[ACS_DRIVE_AXES + i] * d->pos_scale[i]);
        double m = rint(d->tau[i] * d->torque_scale[i]);
        if (m < -32767.0) m = -32767.0;
        if (m > 32767.0) m = 32767.0;
        d->pos[i] = fabs(p) < 9.2e18 ? (long long)p : 0;
        d->vel[i] = fabs(v) < 9.2e18 ? (long long)v : 0;
        d->torque[i] = (long long)m;
    }
    /* every due PDO's fields checked before any is written: all or nothing is sent */
    for (i = 0; i < d->n_pdo; ++i) {
        const acs_drive_pdo *p = &d->pdo[i];
        if (p->trans_type < 1 || p->trans_type > 240 || p->n_fields < 0 ||
            p->n_fields > ACS_DRIVE_MAX_FIELDS)
            return ACS_DRIVE_BAD_ARGS;
        if (sync_count % p->trans_type != 0) continue;
        for (f = 0; f < p->n_fields; ++f) {
            int a = p->axis[f];
            double v;
            if (a < 0 || a >= ACS_DRIVE_AXES) return ACS_DRIVE_BAD_ARGS;
            switch (p->kind[f]) {
            case ACS_DRIVE_POSITION: v = d->plant.x[a] * d->pos_scale[a]; break;
            case ACS_DRIVE_VELOCITY: v = d->plant.x[ACS_DRIVE_AXES + a] * d->pos_scale[a]; break;
            case ACS_DRIVE_TORQUE: v = (double)d->torque[a]; break;
            case ACS_DRIVE_STATUSWORD: v = (double)d->statusword[a]; break;
            case ACS_DRIVE_MODE: v = (double)d->mode[a]; break;
            default: return ACS_DRIVE_BAD_ARGS;
            }
            if (!to_field(v, p->bytes[f], p->sign[f], &values[i][f])) return ACS_DRIVE_RANGE;
        }
        due |= 1u << i;
    }
    for (i = 0; i < d->n_pdo; ++i) {
        acs_drive_pdo *p = &d->pdo[i];
        int at = 0;
        if (!(due & (1u << i))) continue;
        for (f = 0; f < p->n_fields; ++f) {
            put_le(p->data + at, values[i][f], p->bytes[f]);
            at += p->bytes[f];
        }
        if (p->datagram != NULL) {
            memcpy(p->datagram + p->data_offset, p->data, (size_t)p->len);
            if (d->fd >= 0) {
                iov[n_send].iov_base = p->datagram;
                iov[n_send].iov_len = (size_t)p->datagram_len;
                memset(&msgs[n_send], 0, sizeof msgs[n_send]);
                msgs[n_send].msg_hdr.msg_name = (void *)d->dest;
                msgs[n_send].msg_hdr.msg_namelen = (socklen_t)d->dest_len;
                msgs[n_send].msg_hdr.msg_iov = &iov[n_send];
                msgs[n_send].msg_hdr.msg_iovlen = 1;
                ++n_send;
            }
        }
    }
    *due_mask = due;
    if (d->fd < 0 || n_send == 0) {
        for (i = 0; i < d->n_pdo; ++i) *sent += (int)((due >> i) & 1u);
        return ACS_DRIVE_OK;
    }
    /* one system call for every frame of this SYNC; the socket is non-blocking (Python
     * gives a socket with a timeout O_NONBLOCK), and a loopback datagram socket takes a
     * datagram at once or reports why not */
    d->send_errno = 0;
    rc = sendmmsg(d->fd, msgs, (unsigned int)n_send, 0);
    if (rc < 0) {
        d->send_errno = errno;
        return ACS_DRIVE_SEND_FAILED;
    }
    *sent = rc;
    return rc == n_send ? ACS_DRIVE_OK : ACS_DRIVE_SEND_FAILED;
}
