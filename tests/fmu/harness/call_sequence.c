/* Random FMI call sequences against an FMU, checked by an independent model of the
 * standard's state machine.
 *
 * The oracle is written from the standards' text, not from the wrapper's tables:
 *   FMI 2.0.5 section 4.2.4 (Co-Simulation) and 3.2.3 (Model Exchange): the tables of
 *     allowed calls per state, with their numbered conditions for getting and setting
 *     variables (and section 2.2.7 "fmi2SetXXX can be called ... before initialization if
 *     initial = exact or approx: this prevents any changes to the input"); section 2.1.3:
 *     after Error the instance is in state "error".
 *   FMI 3.0.2 section 2.3 "State Machine and Semantics" (and 3.2.1, 4.2.1): the list of
 *     "Allowed Function Calls" of each state and super state; section 2.2.4: an illegal
 *     call or illegal argument must return fmi3Error, Error leads to Terminated, Discard
 *     leaves the FMU "in the same state as before the call" (FMI 3 has no Step Discarded
 *     state).
 *
 * Every call is classified before it is made:
 *   legal    allowed in the current state, valid arguments: any valid status, no crash
 *   illegal  not allowed in the current state (or for this variable in this state):
 *            must return Error
 *   badarg   allowed in the state, but an argument the standard says is wrong (unknown
 *            value reference, wrong array size, NULL where an array or result is needed,
 *            a capability the FMU does not declare): must return Error
 *   loose    a questionable argument the standard leaves to the importer (a value out
 *            of [min, max], a wrong communication point, time going back): any status
 *   seq      a call after which the standard forbids the importer a call the harness
 *            then makes anyway (fmi*Get after fmi*Set without doStep in Step Mode;
 *            fmi2EnterInitializationMode without fmi2SetupExperiment): any status
 *   unspec   the standard's text does not decide (see unspec_reason): any status
 *   tolerated  illegal, but named by a tolerate= argument: a non-conformance the FMU
 *            takes on purpose because common importers make it; any status, counted
 * After every call the model moves as the standard says for the status returned
 * (OK/Warning: the function's transition; Discard: FMI 2 doStep to stepFailed, else no
 * change; Error: FMI 2 error, FMI 3 Terminated; Fatal: fatal). A sequence ends at its
 * first mismatch, always with fmi*FreeFMUState of every state held and fmi*FreeInstance.
 *
 * usage: call_sequence KEY=VALUE...
 *   fmi=2|3 iface=cs|me lib=BINARY.so token=TOKEN sequences=N calls=MAX seed=S
 *   nx=N nz=N dd=0|1 (providesDirectionalDerivative(s) of this interface)
 *   der=VR state=VR (a state derivative and its state, for directional derivatives)
 *   var=VR:CAUSALITY:VARIABILITY:INITIAL:HAS_START:IS_STATE:INITIAL_UNKNOWN:VALUE:MAX
 *     (repeated; causality t i o p c l, variability C F T D N, initial e a c -,
 *     MAX '-' if none)  bad=VR (an unknown value reference)
 *   category=NAME (a log category of the FMU)
 *   flip=FUNCTION:STATE (optional, repeated: invert one entry of the oracle's table,
 *     to show that the check can fail)  only=K (run sequence K only)  trace=1
 *   tolerate=FUNCTION:STATE:CAUSALITY (optional, repeated: setting a variable of this
 *     causality in this state is illegal but tolerated, see "tolerated")
 * Prints "calls N", per function "count NAME KIND accepted refused", each mismatch as
 * "mismatch ...", the first 40 legal calls that returned Error as "refused ..." and their
 * number per function and state as "refused_legal NAME STATE N"; exit 0 if there was no
 * mismatch, 1 otherwise, 2 on bad usage, 3 if the FMU cannot be loaded. A legal call may
 * fail (Error is a valid answer), so a refused legal call is reported, not a mismatch.
 *
 * How the code is made: every FMI function has a runner, r2_NAME or r3_NAME, that picks
 * the arguments of one call, classifies it, makes it and moves the model. Most FMI 2 and
 * FMI 3 functions differ only in their names and types, so a macro per shape of runner
 * (NO_ARGUMENTS, SCALARS, ARRAY_GETTER, ...) makes both versions' runners from one body,
 * each calling its own version's function through its own type (f2.NAME or f3.NAME,
 * see fmi_functions.h); ARRAY2/ARRAY3 absorb FMI 3's extra array lengths. The arguments
 * are picked by helpers shared by both versions; what one version alone has is written
 * out. The tables fns2 and fns3 give each function's allowed states, as the standards'
 * tables do; their order is part of the random sequences (a function is drawn by its
 * index), so it must not change for runs to be reproduced. */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi_functions.h"

/* ------------------------------------------------------------------------
 * Oracle states and call kinds
 * ------------------------------------------------------------------------ */

enum { S_INST, S_INIT, S_EVENT, S_CT, S_STEP, S_FAIL, S_TERM, S_ERR, S_FATAL, N_STATES };
static const char *const state_names[N_STATES] = {
    "instantiated", "initialization", "event", "continuousTime", "step",
    "stepFailed",   "terminated",     "error", "fatal"};
#define B(s) (1u << (s))

enum { K_LEGAL, K_LOOSE, K_UNSPEC, K_TOLERATED, K_SEQ, K_BADARG, K_ILLEGAL, N_KINDS };
static const char *const kind_names[N_KINDS] = {"legal", "loose", "unspec", "tolerated",
                                                "seq",   "badarg", "illegal"};

/* status codes shared by FMI 2 and 3 (fmi2Pending = 5 exists in FMI 2 only) */
enum { ST_OK, ST_WARNING, ST_DISCARD, ST_ERROR, ST_FATAL, ST_PENDING };

/* ------------------------------------------------------------------------
 * Options
 * ------------------------------------------------------------------------ */

typedef struct {
    unsigned vr;
    char causality;   /* t i o p c l */
    char variability; /* C F T D N */
    char initial;     /* e a c - */
    int has_start, is_state, initial_unknown, bad;
    double value, max;
    int has_max;
} Var;

#define MAX_VARS 32
#define MAX_FLIPS 8
static struct {
    int fmi, cs;
    const char *lib, *token, *category;
    long sequences, calls, only;
    uint64_t seed;
    int nx, nz, dd, trace;
    unsigned der, state;
    Var vars[MAX_VARS];
    int n_vars;
    struct {
        const char *fn;
        int state;
    } flips[MAX_FLIPS];
    int n_flips;
    struct {
        const char *fn;
        int state;
        char causality;
    } tolerate[MAX_FLIPS];
    int n_tolerate;
} opt = {.only = -1};

/* ------------------------------------------------------------------------
 * Random numbers: splitmix64, one stream per sequence
 * ------------------------------------------------------------------------ */

static uint64_t rng_state;
static uint64_t rng_next(void) {
    uint64_t z = (rng_state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}
static int rnd(int n) { return (int)(rng_next() % (uint64_t)n); }
static int chance(int percent) { return rnd(100) < percent; }
/* A wild sequence makes wrong arguments at the rates written; a careful one at a
 * quarter of them, so that it gets deep into the state machine. */
static int wild;
static int bad_chance(int percent) { return rnd(wild ? 100 : 400) < percent; }

/* ------------------------------------------------------------------------
 * The instance and the oracle's model of it
 * ------------------------------------------------------------------------ */

typedef struct {
    int state, t_known, setup_done, stop_defined;
    double t, stop;
} Model;

#define N_SLOTS 3
typedef struct {
    void *c;
    Model m;
    int set_since_step; /* Step Mode: a Set since the last doStep */
    void *slot[N_SLOTS];
    Model slot_model[N_SLOTS];
    unsigned char *serial;
    size_t serial_size;
    Model serial_model;
    double x[64];
} Ctx;

typedef struct {
    int kind;
    const char *note;
} Call;

static void escalate(Call *call, int kind, const char *note) {
    if (kind > call->kind) {
        call->kind = kind;
        call->note = note;
    }
}

/* ------------------------------------------------------------------------
 * Results
 * ------------------------------------------------------------------------ */

#define MAX_FNS 96
static long counts[MAX_FNS][N_KINDS][2]; /* [fn][kind][accepted] */
static long refused_legal[MAX_FNS][N_STATES]; /* legal calls that returned Error or Fatal */
static long n_calls, n_mismatches, n_refused_printed, n_log_messages;
static long current_sequence, current_call;

/* ------------------------------------------------------------------------
 * Loggers: FMI 2 messages are printf formats, so format them with no arguments
 * ------------------------------------------------------------------------ */

static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                    fmi2String category, fmi2String message, ...) {
    (void)env;
    (void)name;
    char buffer[4096];
    va_list args;
    va_start(args, message);
    vsnprintf(buffer, sizeof buffer, message, args); /* a stray %s would show under ASan */
    va_end(args);
    if ((int)status < 0 || (int)status > 5 || category == NULL) {
        printf("mismatch %ld %ld logger: status %d category %s\n", current_sequence,
               current_call, (int)status, category ? category : "NULL");
        n_mismatches++;
    }
    n_log_messages++;
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                    fmi3String message) {
    (void)env;
    if ((int)status < 0 || (int)status > 4 || category == NULL || message == NULL) {
        printf("mismatch %ld %ld logger: status %d\n", current_sequence, current_call,
               (int)status);
        n_mismatches++;
    }
    n_log_messages++;
}

/* ------------------------------------------------------------------------
 * Loading: the functions of each version, as f2.NAME and f3.NAME (fmi_functions.h)
 * ------------------------------------------------------------------------ */

#define FMI2_FUNCTIONS(X)                                                                  \
    X(Instantiate) X(FreeInstance) X(SetDebugLogging) X(SetupExperiment)                   \
    X(EnterInitializationMode) X(ExitInitializationMode) X(Terminate) X(Reset)             \
    X(GetReal) X(GetInteger) X(GetBoolean) X(GetString) X(SetReal) X(SetInteger)           \
    X(SetBoolean) X(SetString) X(GetFMUstate) X(SetFMUstate) X(FreeFMUstate)               \
    X(SerializedFMUstateSize) X(SerializeFMUstate) X(DeSerializeFMUstate)                  \
    X(GetDirectionalDerivative) X(EnterEventMode) X(NewDiscreteStates)                     \
    X(EnterContinuousTimeMode) X(CompletedIntegratorStep) X(SetTime)                       \
    X(SetContinuousStates) X(GetDerivatives) X(GetEventIndicators)                         \
    X(GetContinuousStates) X(GetNominalsOfContinuousStates) X(SetRealInputDerivatives)     \
    X(GetRealOutputDerivatives) X(DoStep) X(CancelStep) X(GetStatus) X(GetRealStatus)      \
    X(GetIntegerStatus) X(GetBooleanStatus) X(GetStringStatus)

#define FMI3_FUNCTIONS(X)                                                                  \
    X(InstantiateModelExchange) X(InstantiateCoSimulation) X(FreeInstance)                 \
    X(SetDebugLogging) X(EnterInitializationMode) X(ExitInitializationMode)                \
    X(EnterEventMode) X(Terminate) X(Reset) X(GetFloat64) X(SetFloat64)                    \
    X(GetFloat32) X(SetFloat32) X(GetInt8) X(SetInt8) X(GetUInt8) X(SetUInt8)              \
    X(GetInt16) X(SetInt16) X(GetUInt16) X(SetUInt16) X(GetInt32) X(SetInt32)              \
    X(GetUInt32) X(SetUInt32) X(GetInt64) X(SetInt64) X(GetUInt64) X(SetUInt64)            \
    X(GetBoolean) X(SetBoolean) X(GetString) X(SetString) X(GetBinary) X(SetBinary)        \
    X(GetClock) X(SetClock) X(GetNumberOfVariableDependencies)                             \
    X(GetVariableDependencies) X(GetFMUState) X(SetFMUState) X(FreeFMUState)               \
    X(SerializedFMUStateSize) X(SerializeFMUState) X(DeserializeFMUState)                  \
    X(GetDirectionalDerivative) X(GetAdjointDerivative) X(EnterConfigurationMode)          \
    X(ExitConfigurationMode) X(GetIntervalDecimal) X(GetIntervalFraction)                  \
    X(GetShiftDecimal) X(GetShiftFraction) X(SetIntervalDecimal) X(SetIntervalFraction)    \
    X(SetShiftDecimal) X(SetShiftFraction) X(EvaluateDiscreteStates)                       \
    X(UpdateDiscreteStates) X(EnterContinuousTimeMode) X(CompletedIntegratorStep)          \
    X(SetTime) X(SetContinuousStates) X(GetContinuousStateDerivatives)                     \
    X(GetEventIndicators) X(GetContinuousStates) X(GetNominalsOfContinuousStates)          \
    X(GetNumberOfEventIndicators) X(GetNumberOfContinuousStates) X(EnterStepMode)          \
    X(GetOutputDerivatives) X(DoStep) X(ActivateModelPartition)

FMI_FUNCTIONS(2, FMI2_FUNCTIONS)
FMI_FUNCTIONS(3, FMI3_FUNCTIONS)

static const fmi2CallbackFunctions callbacks2 = {logger2, calloc, free, NULL, NULL};

/* ------------------------------------------------------------------------
 * Variables: the standards' rules per state
 * ------------------------------------------------------------------------ */

/* the last variable is the unknown reference: picked in 1 of 12 (wild) or 48 calls */
static const Var *pick_var(void) {
    return bad_chance(8) ? &opt.vars[opt.n_vars - 1] : &opt.vars[rnd(opt.n_vars - 1)];
}

/* 1 allowed, 0 not allowed, -1 the text does not decide */
static int set_rule(int state, const Var *v) {
    const int input = v->causality == 'i';
    const int tunable = v->causality == 'p' && v->variability == 'T';
    if (v->variability == 'C' || v->causality == 't' || v->causality == 'c') {
        return 0;
    }
    switch (state) {
    case S_INST: /* FMI 2 condition 1 (inputs have no initial, 2.2.7); FMI 3: u, p, x */
        return v->initial == 'e' || v->initial == 'a' || (opt.fmi == 3 && input);
    case S_INIT: /* FMI 2 condition 3; FMI 3 Initialization Mode */
        return v->initial == 'e' || input;
    case S_EVENT: /* FMI 2 condition 4; FMI 3 Event Mode */
    case S_STEP:  /* FMI 2 condition 6; FMI 3 Step Mode */
        return input || tunable;
    case S_CT: /* FMI 2 condition 5; FMI 3 Continuous-Time Mode: continuous inputs, states */
        return (input && v->variability == 'N') || v->is_state;
    default:
        return 0;
    }
}

static const char *unspec_reason;
static int get_rule(int state, const Var *v) {
    if (opt.fmi == 2) {
        if (state == S_INST) {
            return 0;
        }
        if (state == S_INIT && !(v->causality == 'o' || v->initial_unknown)) {
            /* condition 2 names outputs and initial unknowns; 2.1.7 says any value can
             * be inquired after fmi2EnterInitializationMode */
            unspec_reason = "FMI 2 get in Initialization Mode of neither output nor "
                            "initial unknown";
            return -1;
        }
        return 1;
    }
    if (state == S_INST && !v->has_start) {
        if (v->causality == 't') {
            unspec_reason = "FMI 3 get of the independent variable in Instantiated";
            return -1;
        }
        return 0; /* Instantiated: start values only */
    }
    return 1;
}

static const char *current_fn; /* the function being called */
static int tolerated(int state, const Var *v) {
    for (int i = 0; i < opt.n_tolerate; i++) {
        if (strcmp(opt.tolerate[i].fn, current_fn) == 0 && opt.tolerate[i].state == state &&
            opt.tolerate[i].causality == v->causality) {
            return 1;
        }
    }
    return 0;
}

/* Get or Set of Float64 (FMI 3) or Real (FMI 2): choose nvr, references and values. */
static size_t pick_values(Ctx *x, Call *call, int set, unsigned vr[2], double value[2]) {
    const int r = rnd(100);
    const size_t n = r < 5 ? 0 : r < 85 ? 1 : 2;
    for (size_t i = 0; i < n; i++) {
        const Var *v = pick_var();
        /* a careful sequence mostly sets what may be set now */
        for (int again = 0; set && !wild && again < 20 && !set_rule(x->m.state, v) &&
                            !chance(10);
             again++) {
            v = pick_var();
        }
        vr[i] = v->vr;
        if (v->bad) {
            escalate(call, K_BADARG, "unknown value reference");
            value[i] = 1.0;
            continue;
        }
        if (set) {
            value[i] = v->value;
            if (v->causality == 'i') {
                static const double torques[] = {0.5, -2.0, 7.0};
                value[i] = chance(30) ? 1e308 : torques[rnd(3)]; /* 1e308: steps discard */
                if (bad_chance(2)) {
                    value[i] = NAN;
                    escalate(call, K_LOOSE, "NaN input");
                } else if (v->has_max && value[i] > v->max) {
                    escalate(call, K_LOOSE, "value above max");
                }
            } else if (v->has_max && bad_chance(10)) {
                value[i] = 2.0 * v->max + 1.0;
                escalate(call, K_LOOSE, "value above max");
            }
            if (!set_rule(x->m.state, v)) {
                escalate(call, tolerated(x->m.state, v) ? K_TOLERATED : K_ILLEGAL,
                         "variable not settable in this state");
            }
        } else {
            const int g = get_rule(x->m.state, v);
            if (g == 0) {
                escalate(call, K_ILLEGAL, "variable not gettable in this state");
            } else if (g < 0) {
                escalate(call, K_UNSPEC, unspec_reason);
            }
        }
    }
    if (!set && x->set_since_step && x->m.state == S_STEP && n > 0) {
        escalate(call, K_SEQ, "get after set without doStep (importer rule)");
    }
    return n;
}

/* ------------------------------------------------------------------------
 * Function tables
 * ------------------------------------------------------------------------ */

typedef int (*Runner)(Ctx *x, Call *call);
typedef struct {
    const char *name;
    unsigned me, cs; /* states in which the standard allows the call */
    Runner run;
} Fn;

static Fn *fns;
static int n_fns;

static int legal_in(const Fn *f, int state) {
    const unsigned mask = opt.cs ? f->cs : f->me;
    int legal = (mask >> state) & 1u;
    for (int i = 0; i < opt.n_flips; i++) {
        if (strcmp(opt.flips[i].fn, f->name) == 0 && opt.flips[i].state == state) {
            legal = !legal;
        }
    }
    return legal;
}

static int accepted(int status) { return status == ST_OK || status == ST_WARNING; }

/* The transition of a call that was accepted (legal or not). */
static void restart_model(Ctx *x) {
    memset(&x->m, 0, sizeof x->m);
    x->m.state = S_INST;
    x->set_since_step = 0;
}

/* ------------------------------------------------------------------------
 * Runners: r2_NAME and r3_NAME make one call of fmi2NAME or fmi3NAME (see "How the
 * code is made" at the top): the helpers that pick arguments for both versions, the
 * macros that make both versions' runners, MACRO(V, ...) expanding to rV_NAME with
 * fmiV types, then the runners of one version alone
 * ------------------------------------------------------------------------ */

/* FMI 3 passes an array's length after it where FMI 2 passes none: ARRAY##V(a, n) is
 * the argument list of one array (FMI 2 drops n, so that one body serves both). */
#define ARRAY2(a, n) ((void)(n), (a))
#define ARRAY3(a, n) (a), (n)

/* With the chance given (see bad_chance), a pointer argument goes NULL: a wrong one. */
static int null_arg(Call *call, int percent, const char *note) {
    if (bad_chance(percent)) {
        escalate(call, K_BADARG, note);
        return 1;
    }
    return 0;
}

/* the arguments of fmi*SetDebugLogging */
static size_t debug_logging_args(Call *call, int *on, const char *categories[2],
                                 const char *const **list) {
    const int r = rnd(wild ? 6 : 3);
    *on = r != 0;
    *list = NULL;
    categories[0] = opt.category;
    categories[1] = NULL;
    switch (r) {
    case 0:
    case 1: return 0;
    case 2: *list = categories; return 1;
    case 3:
        categories[0] = "noSuchCategory";
        *list = categories;
        escalate(call, K_LOOSE, "unknown log category");
        return 1;
    case 4: escalate(call, K_BADARG, "categories NULL with nCategories = 2"); return 2;
    default:
        categories[0] = NULL;
        *list = categories;
        escalate(call, K_BADARG, "categories[0] NULL");
        return 1;
    }
}

/* the experiment of fmi2SetupExperiment and of fmi3EnterInitializationMode */
typedef struct {
    int tolerance_defined, stop_defined;
    double start, stop;
} Experiment;
static Experiment experiment_args(Call *call) {
    Experiment e;
    e.start = chance(50) ? 0.0 : 0.5;
    e.stop_defined = chance(30);
    e.stop = e.start + (chance(50) ? 0.02 : 1.0);
    if (bad_chance(5)) {
        e.stop = e.start - 1.0;
        escalate(call, K_LOOSE, "stopTime < startTime");
    }
    if (bad_chance(3)) {
        e.start = NAN;
        escalate(call, K_LOOSE, "startTime NaN");
    }
    e.tolerance_defined = chance(50); /* last: the order of the draws makes the sequence */
    return e;
}

/* Get or Set of Float64 (FMI 2: Real): pick_values, then either (FMI 3 only) nValues
 * wrong or the array a wrong call gives as NULL (values of a Get, references of a Set). */
typedef struct {
    size_t n, n_values;
    int null_array;
} Scalars;
static Scalars scalar_args(Ctx *x, Call *call, int set, unsigned vr[2], double value[2],
                           const char *null_note) {
    Scalars a = {pick_values(x, call, set, vr, value), 0, 0};
    a.n_values = a.n;
    if (opt.fmi == 3 && bad_chance(4)) {
        a.n_values = a.n + 1;
        escalate(call, K_BADARG, "nValues != nValueReferences (scalars)");
    } else if (a.n > 0) {
        a.null_array = null_arg(call, 3, null_note);
    }
    return a;
}

/* Get or Set of the other variable types: the FMU has Float64 (FMI 2: Real) variables
 * only, so nvr > 0 is an unknown reference. (FMI 2's tables forbid these sets in
 * Continuous-Time Mode whatever nvr is.) */
static size_t other_refs(Ctx *x, Call *call, int set, unsigned vr[1]) {
    if (chance(15)) {
        if (opt.fmi == 3 && set && x->m.state == S_CT) {
            escalate(call, K_UNSPEC, "FMI 3 set of no variable of a type in CT mode");
        }
        return 0;
    }
    vr[0] = pick_var()->vr;
    escalate(call, K_BADARG, "no variable of this type has this value reference");
    return 1;
}

/* Directional derivative of der(x) by x: n unknowns and knowns (1, or 0), nSeed (FMI 3
 * only), and whether the seed goes NULL (returned). r in a wild sequence: 0-4 nothing
 * asked, 5-9 an unknown reference, FMI 3 10-13 nSeed wrong, then 3 in 100 seed NULL. */
static int derivative_args(Call *call, unsigned unknown[1], size_t *n, size_t *n_seed) {
    const int wrong_seed = opt.fmi == 3 ? 4 : 0; /* FMI 2 has no nSeed to get wrong */
    const int r = rnd(wild ? 100 : 400);
    *n = *n_seed = 1;
    if (r < 5) {
        *n = *n_seed = 0;
    } else if (r < 10) {
        unknown[0] = opt.vars[opt.n_vars - 1].vr; /* the last is the unknown reference */
        escalate(call, K_BADARG, "unknown value reference");
    } else if (r < 10 + wrong_seed) {
        *n_seed = 2;
        escalate(call, K_BADARG, "nSeed != nKnowns");
    } else if (r < 13 + wrong_seed) {
        escalate(call, K_BADARG, opt.fmi == 2 ? "dvKnown NULL" : "seed NULL");
        return 1;
    }
    return 0;
}

static double next_time(Ctx *x, Call *call) {
    double t = (x->m.t_known ? x->m.t : 0.0) + 1e-3 * (1 + rnd(5));
    if (bad_chance(4)) {
        t = NAN;
        escalate(call, K_LOOSE, "time NaN");
    } else if (bad_chance(4)) {
        t = -10.0;
        escalate(call, K_LOOSE, "time before startTime");
    }
    return t;
}

/* nx-sized arrays: the right size, one short, or NULL */
static size_t array_args(Call *call, size_t n, int *null_it) {
    const int r = rnd(wild ? 100 : 400);
    *null_it = 0;
    if (r < 5) {
        escalate(call, K_BADARG, "array size one more than the FMU has");
        return n + 1;
    }
    if (r < 8 && n > 0) {
        escalate(call, K_BADARG, "array size one short");
        return n - 1;
    }
    if (r < 11 && n > 0) {
        *null_it = 1;
        escalate(call, K_BADARG, "array NULL");
    }
    return n;
}

/* Communication point and step: valid ones continue at the FMU's time. */
static void step_args(Ctx *x, Call *call, double *cp, double *h) {
    static const double steps[] = {1e-3, 2.5e-3, 1e-2};
    *h = steps[rnd(3)];
    *cp = x->m.t;
    if (!x->m.t_known) {
        escalate(call, K_LOOSE, "the FMU's time is not known to the importer");
    }
    const int r = rnd(wild ? 100 : 400);
    if (r < 4) {
        *cp = x->m.t + 0.5;
        escalate(call, K_LOOSE, "currentCommunicationPoint is not the FMU's time");
    } else if (r < 7) {
        *h = r == 4 ? 0.0 : r == 5 ? -1e-3 : NAN;
        escalate(call, K_LOOSE, "communicationStepSize not > 0");
    }
    if (x->m.stop_defined && *cp + *h > x->m.stop + 1e-12) {
        /* FMI 3 (section 2.3.2): "the FMU has to return fmi3Error" past stopTime */
        escalate(call, opt.fmi == 3 ? K_BADARG : K_LOOSE, "step past stopTime");
    }
}

/* After fmi*DoStep: the Sets before it are taken; accepted, the FMU is at cp + h. */
static void after_step(Ctx *x, int status, double cp, double h) {
    x->set_since_step = 0;
    if (accepted(status)) {
        x->m.t = cp + h;
    }
}

/* --- runners of both versions, one macro per shape ------------------------- */

/* A call without arguments; `effect` is how the model moves if it is accepted. */
#define NO_ARGUMENTS(V, name, effect)                                                      \
    static int r##V##_##name(Ctx *x, Call *call) {                                         \
        (void)call;                                                                        \
        const int s = f##V.name(x->c);                                                     \
        if (accepted(s)) {                                                                 \
            effect;                                                                        \
        }                                                                                  \
        return s;                                                                          \
    }
/* The same for both versions: M(2, ...) and M(3, ...). */
#define BOTH(M, ...) M(2, __VA_ARGS__) M(3, __VA_ARGS__)

/* FMI 3: eventModeUsed = false, so Co-Simulation goes on in Step Mode */
BOTH(NO_ARGUMENTS, ExitInitializationMode, x->m.state = opt.cs ? S_STEP : S_EVENT)
BOTH(NO_ARGUMENTS, Terminate, x->m.state = S_TERM)
BOTH(NO_ARGUMENTS, Reset, restart_model(x))
BOTH(NO_ARGUMENTS, EnterEventMode, x->m.state = S_EVENT)
BOTH(NO_ARGUMENTS, EnterContinuousTimeMode, x->m.state = S_CT)
NO_ARGUMENTS(3, EnterStepMode, x->m.state = S_STEP)
/* calls the tables never allow here (see there): the model has no move for them */
NO_ARGUMENTS(2, CancelStep, )
NO_ARGUMENTS(3, EnterConfigurationMode, )
NO_ARGUMENTS(3, ExitConfigurationMode, )
NO_ARGUMENTS(3, EvaluateDiscreteStates, )

/* fmi2SetupExperiment, fmi3EnterInitializationMode: accepted, the FMU's time is the
 * start time, and `effect` */
#define EXPERIMENT(V, name, effect)                                                        \
    static int r##V##_##name(Ctx *x, Call *call) {                                         \
        const Experiment e = experiment_args(call);                                        \
        const int s =                                                                      \
            f##V.name(x->c, e.tolerance_defined, 1e-6, e.start, e.stop_defined, e.stop);  \
        if (accepted(s)) {                                                                 \
            x->m.t = e.start;                                                              \
            x->m.stop_defined = e.stop_defined;                                            \
            x->m.stop = e.stop;                                                            \
            effect;                                                                        \
        }                                                                                  \
        return s;                                                                          \
    }
EXPERIMENT(2, SetupExperiment, x->m.setup_done = 1)
EXPERIMENT(3, EnterInitializationMode, x->m.state = S_INIT; x->m.t_known = 1)

#define SET_DEBUG_LOGGING(V)                                                               \
    static int r##V##_SetDebugLogging(Ctx *x, Call *call) {                                \
        int on;                                                                            \
        const char *categories[2];                                                         \
        const char *const *list;                                                           \
        const size_t n = debug_logging_args(call, &on, categories, &list);                 \
        return f##V.SetDebugLogging(x->c, on, n, list);                                    \
    }
SET_DEBUG_LOGGING(2)
SET_DEBUG_LOGGING(3)

/* Float64 (FMI 2: Real); a Set in Step Mode must be followed by a doStep before a Get */
#define SCALARS(V, T, vr_null, values_null)                                                \
    static int r##V##_Get##T(Ctx *x, Call *call) {                                         \
        unsigned vr[2];                                                                    \
        double value[3] = {0, 0, 0}; /* FMI 3: nValues may be one more */                  \
        const Scalars a = scalar_args(x, call, 0, vr, value, values_null);                 \
        return f##V.Get##T(x->c, vr, a.n, ARRAY##V(a.null_array ? NULL : value, a.n_values)); \
    }                                                                                      \
    static int r##V##_Set##T(Ctx *x, Call *call) {                                         \
        unsigned vr[2];                                                                    \
        double value[3] = {0, 0, 0};                                                       \
        const Scalars a = scalar_args(x, call, 1, vr, value, vr_null);                     \
        const int s =                                                                      \
            f##V.Set##T(x->c, a.null_array ? NULL : vr, a.n, ARRAY##V(value, a.n_values)); \
        if (accepted(s) && !a.null_array && a.n > 0 && x->m.state == S_STEP) {             \
            x->set_since_step = 1;                                                         \
        }                                                                                  \
        return s;                                                                          \
    }
SCALARS(2, Real, "vr[] NULL", "value[] NULL")
SCALARS(3, Float64, "valueReferences[] NULL", "values[] NULL")

/* the types the FMU has no variable of: `one` is the value a Set gives */
#define OTHER(V, T, ctype, one)                                                            \
    static int r##V##_Get##T(Ctx *x, Call *call) {                                         \
        unsigned vr[1];                                                                    \
        ctype v[1];                                                                        \
        const size_t n = other_refs(x, call, 0, vr);                                       \
        return f##V.Get##T(x->c, vr, n, ARRAY##V(v, n));                                   \
    }                                                                                      \
    static int r##V##_Set##T(Ctx *x, Call *call) {                                         \
        unsigned vr[1];                                                                    \
        const ctype v[1] = {one};                                                          \
        const size_t n = other_refs(x, call, 1, vr);                                       \
        return f##V.Set##T(x->c, vr, n, ARRAY##V(v, n));                                   \
    }
OTHER(2, Integer, fmi2Integer, 1)
OTHER(2, Boolean, fmi2Boolean, fmi2True)
OTHER(2, String, fmi2String, "x")
OTHER(3, Float32, fmi3Float32, 1.0f)
OTHER(3, Int8, fmi3Int8, 1)
OTHER(3, UInt8, fmi3UInt8, 1)
OTHER(3, Int16, fmi3Int16, 1)
OTHER(3, UInt16, fmi3UInt16, 1)
OTHER(3, Int32, fmi3Int32, 1)
OTHER(3, UInt32, fmi3UInt32, 1)
OTHER(3, Int64, fmi3Int64, 1)
OTHER(3, UInt64, fmi3UInt64, 1)
OTHER(3, Boolean, fmi3Boolean, fmi3True)
OTHER(3, String, fmi3String, "x")

#define GET_DIRECTIONAL_DERIVATIVE(V)                                                      \
    static int r##V##_GetDirectionalDerivative(Ctx *x, Call *call) {                       \
        unsigned unknown[1] = {opt.der};                                                   \
        const unsigned known[1] = {opt.state};                                             \
        const double seed[1] = {1.0};                                                      \
        double sensitivity[2];                                                             \
        size_t n, n_seed;                                                                  \
        const int null_seed = derivative_args(call, unknown, &n, &n_seed);                 \
        return f##V.GetDirectionalDerivative(x->c, unknown, n, known, n,                   \
                                             ARRAY##V(null_seed ? NULL : seed, n_seed),    \
                                             ARRAY##V(sensitivity, n));                    \
    }
GET_DIRECTIONAL_DERIVATIVE(2)
GET_DIRECTIONAL_DERIVATIVE(3)

/* Input and output derivatives: the FMU declares canInterpolateInputs = false and
 * maxOutputDerivativeOrder = 0, so asking for one (nvr = 1) is a wrong argument. */
#define IO_DERIVATIVES(V, name, order_type, vr0, capability)                               \
    static int r##V##_##name(Ctx *x, Call *call) {                                         \
        const unsigned vr[1] = {vr0};                                                      \
        const order_type order[1] = {1};                                                   \
        double v[1] = {0.0};                                                               \
        const size_t n = bad_chance(60) ? 1 : 0;                                           \
        if (n > 0) {                                                                       \
            escalate(call, K_BADARG, capability);                                          \
        }                                                                                  \
        return f##V.name(x->c, vr, n, order, ARRAY##V(v, n));                              \
    }
IO_DERIVATIVES(2, SetRealInputDerivatives, fmi2Integer, opt.vars[0].vr,
               "canInterpolateInputs = false")
IO_DERIVATIVES(2, GetRealOutputDerivatives, fmi2Integer, opt.state,
               "maxOutputDerivativeOrder = 0")
IO_DERIVATIVES(3, GetOutputDerivatives, fmi3Int32, opt.state, "maxOutputDerivativeOrder = 0")

/* One of the two results goes NULL now and then: FMI 2 tests the first
 * (enterEventMode), FMI 3 the second (terminateSimulation). */
#define COMPLETED_INTEGRATOR_STEP(V, null_at)                                              \
    static int r##V##_CompletedIntegratorStep(Ctx *x, Call *call) {                        \
        static const char *const notes[2] = {"enterEventMode NULL",                        \
                                             "terminateSimulation NULL"};                  \
        fmi##V##Boolean results[2];                                                        \
        fmi##V##Boolean *out[2] = {&results[0], &results[1]};                              \
        if (null_arg(call, 4, notes[null_at])) {                                           \
            out[null_at] = NULL;                                                           \
        }                                                                                  \
        return f##V.CompletedIntegratorStep(x->c, fmi##V##True, out[0], out[1]);           \
    }
COMPLETED_INTEGRATOR_STEP(2, 0)
COMPLETED_INTEGRATOR_STEP(3, 1)

#define SET_TIME(V)                                                                        \
    static int r##V##_SetTime(Ctx *x, Call *call) {                                        \
        const double t = next_time(x, call);                                               \
        const int s = f##V.SetTime(x->c, t);                                               \
        if (accepted(s)) {                                                                 \
            x->m.t = t;                                                                    \
        }                                                                                  \
        return s;                                                                          \
    }
SET_TIME(2)
SET_TIME(3)

/* An array result of `size` elements (see array_args). */
#define ARRAY_GETTER(V, name, size)                                                        \
    static int r##V##_##name(Ctx *x, Call *call) {                                         \
        int null_it;                                                                       \
        const size_t n = array_args(call, (size_t)(size), &null_it);                       \
        double v[65];                                                                      \
        return f##V.name(x->c, null_it ? NULL : v, n);                                     \
    }
ARRAY_GETTER(2, GetDerivatives, opt.nx)
ARRAY_GETTER(3, GetContinuousStateDerivatives, opt.nx)
BOTH(ARRAY_GETTER, GetEventIndicators, opt.nz)
BOTH(ARRAY_GETTER, GetNominalsOfContinuousStates, opt.nx)

/* The continuous states: a Get keeps them, a Set gives them back (NaN now and then). */
#define CONTINUOUS_STATES(V)                                                               \
    static int r##V##_SetContinuousStates(Ctx *x, Call *call) {                            \
        int null_it;                                                                       \
        const size_t n = array_args(call, (size_t)opt.nx, &null_it);                       \
        double v[65];                                                                      \
        memcpy(v, x->x, sizeof x->x);                                                      \
        if (bad_chance(4) && n > 0) {                                                      \
            v[0] = NAN;                                                                    \
            escalate(call, K_LOOSE, "state NaN");                                          \
        }                                                                                  \
        return f##V.SetContinuousStates(x->c, null_it ? NULL : v, n);                      \
    }                                                                                      \
    static int r##V##_GetContinuousStates(Ctx *x, Call *call) {                            \
        int null_it;                                                                       \
        const size_t n = array_args(call, (size_t)opt.nx, &null_it);                       \
        double v[65];                                                                      \
        const int s = f##V.GetContinuousStates(x->c, null_it ? NULL : v, n);               \
        if (accepted(s) && !null_it && n == (size_t)opt.nx) {                              \
            memcpy(x->x, v, sizeof(double) * n);                                           \
        }                                                                                  \
        return s;                                                                          \
    }
CONTINUOUS_STATES(2)
CONTINUOUS_STATES(3)

/* --- the FMU state functions: the same arguments in both versions ---------- */

/* One runner each serves both tables: the call goes to the version loaded. */
#define BY_VERSION(call2, call3) (opt.fmi == 2 ? (int)(call2) : (int)(call3))
static int fmu_get_state(void *c, void **s) {
    return BY_VERSION(f2.GetFMUstate(c, s), f3.GetFMUState(c, s));
}
static int fmu_set_state(void *c, void *s) {
    return BY_VERSION(f2.SetFMUstate(c, s), f3.SetFMUState(c, s));
}
static int fmu_free_state(void *c, void **s) {
    return BY_VERSION(f2.FreeFMUstate(c, s), f3.FreeFMUState(c, s));
}
static int fmu_state_size(void *c, void *s, size_t *size) {
    return BY_VERSION(f2.SerializedFMUstateSize(c, s, size),
                      f3.SerializedFMUStateSize(c, s, size));
}
static int fmu_serialize(void *c, void *s, unsigned char *buffer, size_t size) {
    return BY_VERSION(f2.SerializeFMUstate(c, s, (fmi2Byte *)buffer, size),
                      f3.SerializeFMUState(c, s, buffer, size));
}
static int fmu_deserialize(void *c, const unsigned char *buffer, size_t size, void **s) {
    return BY_VERSION(f2.DeSerializeFMUstate(c, (const fmi2Byte *)buffer, size, s),
                      f3.DeserializeFMUState(c, buffer, size, s));
}

/* Get and Free take the address of a slot: a random one, or (a wrong call) NULL. */
static void **slot_address(Ctx *x, Call *call, int *k) {
    *k = rnd(N_SLOTS);
    return null_arg(call, 3, "FMUstate NULL") ? NULL : &x->slot[*k];
}

static int r_GetFMUState(Ctx *x, Call *call) {
    int k;
    /* *FMUstate != NULL: a state given back for reuse (allowed by both standards) */
    void **slot = slot_address(x, call, &k);
    const int s = fmu_get_state(x->c, slot);
    if (accepted(s) && slot != NULL) {
        x->slot_model[k] = x->m;
    }
    return s;
}

/* a slot holding a state, if there is one (mostly) */
static int held_slot(const Ctx *x) {
    int k = rnd(N_SLOTS);
    for (int again = 0; again < N_SLOTS && x->slot[k] == NULL && !chance(10); again++) {
        k = (k + 1) % N_SLOTS;
    }
    return k;
}

static int r_SetFMUState(Ctx *x, Call *call) {
    const int k = held_slot(x);
    if (x->slot[k] == NULL) {
        escalate(call, K_BADARG, "FMUstate NULL");
    }
    const int s = fmu_set_state(x->c, x->slot[k]);
    if (accepted(s) && x->slot[k] != NULL) {
        x->m = x->slot_model[k];
        x->set_since_step = 0;
    }
    return s;
}

static int r_FreeFMUState(Ctx *x, Call *call) {
    int k;
    /* *FMUstate == NULL: the call is ignored (both standards) */
    void **slot = slot_address(x, call, &k);
    const int s = fmu_free_state(x->c, slot);
    if (accepted(s) && slot != NULL && *slot != NULL) {
        printf("mismatch %ld %ld FreeFMUState returned %d but left the state\n",
               current_sequence, current_call, s);
        n_mismatches++;
    }
    return s;
}

static int r_SerializedFMUStateSize(Ctx *x, Call *call) {
    const int k = held_slot(x);
    size_t size = 0;
    if (x->slot[k] == NULL) {
        escalate(call, K_BADARG, "FMUstate NULL");
    }
    if (bad_chance(3)) {
        escalate(call, K_BADARG, "size NULL");
        return fmu_state_size(x->c, x->slot[k], NULL);
    }
    return fmu_state_size(x->c, x->slot[k], &size);
}

static int r_SerializeFMUState(Ctx *x, Call *call) {
    const int k = held_slot(x);
    size_t size = 0;
    if (x->slot[k] == NULL) {
        escalate(call, K_BADARG, "FMUstate NULL");
        unsigned char dummy[8];
        return fmu_serialize(x->c, NULL, dummy, sizeof dummy);
    }
    /* the size is taken outside the sequence: the state is valid here */
    if (!accepted(fmu_state_size(x->c, x->slot[k], &size)) || size == 0 || size > (1u << 24)) {
        size = 64;
    }
    const size_t given = bad_chance(5) ? size - 1 : size;
    if (given != size) {
        escalate(call, K_BADARG, "size smaller than fmi*SerializedFMUstateSize");
    }
    unsigned char *buffer = malloc(size);
    const int s = fmu_serialize(x->c, x->slot[k], buffer, given);
    if (accepted(s) && given == size) {
        free(x->serial);
        x->serial = buffer;
        x->serial_size = size;
        x->serial_model = x->slot_model[k];
    } else {
        free(buffer);
    }
    return s;
}

static int r_DeserializeFMUState(Ctx *x, Call *call) {
    const int k = rnd(N_SLOTS);
    if (x->serial == NULL) {
        unsigned char junk[16] = "not a state";
        escalate(call, K_BADARG, "bytes that are no serialized state");
        return fmu_deserialize(x->c, junk, sizeof junk, &x->slot[k]);
    }
    size_t size = x->serial_size;
    unsigned char *copy = malloc(size);
    memcpy(copy, x->serial, size);
    const int r = rnd(wild ? 100 : 400);
    if (r < 4) {
        copy[0] ^= 0x55u;
        escalate(call, K_BADARG, "corrupted serialized state");
    } else if (r < 8) {
        size -= 1;
        escalate(call, K_BADARG, "size one short");
    }
    const int s = fmu_deserialize(x->c, copy, size, &x->slot[k]);
    if (accepted(s) && r >= 8) {
        x->slot_model[k] = x->serial_model;
    }
    free(copy);
    return s;
}

/* --- FMI 2 alone ------------------------------------------------------------- */

static int r2_EnterInitializationMode(Ctx *x, Call *call) {
    if (!x->m.setup_done) {
        escalate(call, K_SEQ, "fmi2SetupExperiment not called before (importer rule)");
    }
    const int s = f2.EnterInitializationMode(x->c);
    if (accepted(s)) {
        x->m.state = S_INIT;
        x->m.t_known = x->m.setup_done;
    }
    return s;
}

static int r2_NewDiscreteStates(Ctx *x, Call *call) {
    fmi2EventInfo info;
    return f2.NewDiscreteStates(x->c, null_arg(call, 4, "eventInfo NULL") ? NULL : &info);
}

static int r2_DoStep(Ctx *x, Call *call) {
    double cp, h;
    step_args(x, call, &cp, &h);
    const int s = f2.DoStep(x->c, cp, h, chance(50));
    after_step(x, s, cp, h);
    if (s == ST_DISCARD) {
        x->m.state = S_FAIL; /* FMI 2.0.5 section 4.2.4: stepFailed */
        x->m.t_known = 0;
    }
    return s;
}

/* FMI 2 defines no status for a NULL result of a status the FMU does not provide
 * (section 4.2.3: Discard "if a status is required which cannot be retrieved") */
static fmi2StatusKind status_kind(Call *call) {
    if (bad_chance(5)) {
        escalate(call, K_LOOSE, "no such fmi2StatusKind");
        return (fmi2StatusKind)7;
    }
    return (fmi2StatusKind)rnd(4);
}
/* fmi2GetStatus (T empty), fmi2GetRealStatus, ...: the result of type ctype */
#define GET_STATUS(T, ctype)                                                               \
    static int r2_Get##T##Status(Ctx *x, Call *call) {                                     \
        ctype v;                                                                           \
        const fmi2StatusKind k = status_kind(call);                                        \
        const int null_it = bad_chance(3);                                                 \
        if (null_it) {                                                                     \
            escalate(call, K_LOOSE, "value NULL (FMI 2: Discard or Error)");               \
        }                                                                                  \
        return f2.Get##T##Status(x->c, k, null_it ? NULL : &v);                            \
    }
GET_STATUS(, fmi2Status)
GET_STATUS(Real, fmi2Real)
GET_STATUS(Integer, fmi2Integer)
GET_STATUS(Boolean, fmi2Boolean)
GET_STATUS(String, fmi2String)

/* --- FMI 3 alone ------------------------------------------------------------- */

static int r3_GetBinary(Ctx *x, Call *call) {
    unsigned vr[1];
    size_t sizes[1];
    fmi3Binary v[1];
    const size_t n = other_refs(x, call, 0, vr);
    return f3.GetBinary(x->c, vr, n, sizes, v, n);
}
static int r3_SetBinary(Ctx *x, Call *call) {
    unsigned vr[1];
    static const fmi3Byte bytes[1] = {1};
    const size_t sizes[1] = {1};
    const fmi3Binary v[1] = {bytes};
    const size_t n = other_refs(x, call, 1, vr);
    return f3.SetBinary(x->c, vr, n, sizes, v, n);
}

/* Clocks: the FMU has none, so every value reference is wrong. */
static const unsigned *clock_ref(Call *call) {
    static unsigned vr[1];
    vr[0] = pick_var()->vr;
    escalate(call, K_BADARG, "not a Clock");
    return vr;
}
/* what the Set functions give and the Get functions are given */
static const struct {
    fmi3Clock clock[1];
    double decimal[1];
    fmi3UInt64 counter[1], resolution[1];
} clock_in = {{fmi3ClockActive}, {0.1}, {1}, {10}};
static struct {
    fmi3Clock clock[1];
    double decimal[1];
    fmi3UInt64 counter[1], resolution[1];
    fmi3IntervalQualifier qualifier[1];
} clock_out;
/* fmi3NAME(instance, valueReferences, 1, the arrays) */
#define CLOCK_CALL(name, ...)                                                              \
    static int r3_##name(Ctx *x, Call *call) {                                             \
        return f3.name(x->c, clock_ref(call), 1, __VA_ARGS__);                             \
    }
CLOCK_CALL(GetClock, clock_out.clock)
CLOCK_CALL(SetClock, clock_in.clock)
CLOCK_CALL(GetIntervalDecimal, clock_out.decimal, clock_out.qualifier)
CLOCK_CALL(GetIntervalFraction, clock_out.counter, clock_out.resolution, clock_out.qualifier)
CLOCK_CALL(GetShiftDecimal, clock_out.decimal)
CLOCK_CALL(GetShiftFraction, clock_out.counter, clock_out.resolution)
CLOCK_CALL(SetIntervalDecimal, clock_in.decimal)
CLOCK_CALL(SetIntervalFraction, clock_in.counter, clock_in.resolution)
CLOCK_CALL(SetShiftDecimal, clock_in.decimal)
CLOCK_CALL(SetShiftFraction, clock_in.counter, clock_in.resolution)
static int r3_ActivateModelPartition(Ctx *x, Call *call) {
    return f3.ActivateModelPartition(x->c, clock_ref(call)[0], x->m.t);
}

static int r3_GetNumberOfVariableDependencies(Ctx *x, Call *call) {
    size_t n;
    (void)call;
    return f3.GetNumberOfVariableDependencies(x->c, opt.state, &n);
}
static int r3_GetVariableDependencies(Ctx *x, Call *call) {
    size_t e[1], ei[1];
    fmi3ValueReference ind[1];
    fmi3DependencyKind k[1];
    (void)call;
    return f3.GetVariableDependencies(x->c, opt.der, e, ind, ei, k, 1);
}

static int r3_GetAdjointDerivative(Ctx *x, Call *call) {
    const unsigned unknown[1] = {opt.der}, known[1] = {opt.state};
    const double seed[1] = {1.0};
    double sensitivity[1];
    (void)call;
    return f3.GetAdjointDerivative(x->c, unknown, 1, known, 1, seed, 1, sensitivity, 1);
}

static int r3_UpdateDiscreteStates(Ctx *x, Call *call) {
    fmi3Boolean a, b, c, d, e;
    double t;
    const int null_it = null_arg(call, 4, "nextEventTime NULL");
    return f3.UpdateDiscreteStates(x->c, &a, &b, &c, &d, &e, null_it ? NULL : &t);
}

static void check_count(const char *what, int status, size_t n, int expected) {
    if (accepted(status) && n != (size_t)expected) {
        printf("mismatch %ld %ld %s = %zu, modelDescription.xml says %d\n", current_sequence,
               current_call, what, n, expected);
        n_mismatches++;
    }
}
/* fmi3GetNumberOfWHAT: the count must be what modelDescription.xml says */
#define GET_NUMBER_OF(what, expected)                                                      \
    static int r3_GetNumberOf##what(Ctx *x, Call *call) {                                  \
        size_t n = 0;                                                                      \
        if (null_arg(call, 4, "n" #what " NULL")) {                                        \
            return f3.GetNumberOf##what(x->c, NULL);                                       \
        }                                                                                  \
        const int s = f3.GetNumberOf##what(x->c, &n);                                      \
        check_count("n" #what, s, n, expected);                                            \
        return s;                                                                          \
    }
GET_NUMBER_OF(EventIndicators, opt.nz)
GET_NUMBER_OF(ContinuousStates, opt.nx)

static int r3_DoStep(Ctx *x, Call *call) {
    double cp, h, last = NAN;
    fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
    step_args(x, call, &cp, &h);
    const int null_last = null_arg(call, 3, "lastSuccessfulTime NULL");
    const int s = f3.DoStep(x->c, cp, h, chance(50), &event, &terminate, &early,
                            null_last ? NULL : &last);
    if (null_last) {
        return s; /* a wrong call: the model does not move */
    }
    after_step(x, s, cp, h);
    if (accepted(s) && (event || early)) {
        printf("mismatch %ld %ld fmi3DoStep: eventHandlingNeeded %d earlyReturn %d with "
               "eventModeUsed = earlyReturnAllowed = false\n",
               current_sequence, current_call, (int)event, (int)early);
        n_mismatches++;
    } else if (s == ST_DISCARD) {
        /* FMI 3.0.2 section 2.2.4: Discard leaves the state as it was; the time the
         * FMU reached is lastSuccessfulTime */
        x->m.t = last;
        x->m.t_known = isfinite(last);
    }
    return s;
}

/* --- the tables -------------------------------------------------------------- */

/* FMI 2.0.5 tables 4.2.4 (CS) and 3.2.3 (ME), columns as in the standard */
#define CS2_LIVE (B(S_INST) | B(S_INIT) | B(S_STEP) | B(S_FAIL) | B(S_TERM) | B(S_ERR))
#define ME2_LIVE (B(S_INST) | B(S_INIT) | B(S_EVENT) | B(S_CT) | B(S_TERM) | B(S_ERR))
#define CS2_GET (B(S_INIT) | B(S_STEP) | B(S_FAIL) | B(S_TERM) | B(S_ERR))
#define ME2_GET (B(S_INIT) | B(S_EVENT) | B(S_CT) | B(S_TERM) | B(S_ERR))
static Fn fns2[] = {
    {"fmi2SetDebugLogging", ME2_LIVE, CS2_LIVE, r2_SetDebugLogging},
    {"fmi2SetupExperiment", B(S_INST), B(S_INST), r2_SetupExperiment},
    {"fmi2EnterInitializationMode", B(S_INST), B(S_INST), r2_EnterInitializationMode},
    {"fmi2ExitInitializationMode", B(S_INIT), B(S_INIT), r2_ExitInitializationMode},
    {"fmi2Terminate", B(S_EVENT) | B(S_CT), B(S_STEP) | B(S_FAIL), r2_Terminate},
    {"fmi2Reset", ME2_LIVE, CS2_LIVE, r2_Reset},
    {"fmi2GetReal", ME2_GET, CS2_GET, r2_GetReal},
    {"fmi2GetInteger", ME2_GET, CS2_GET, r2_GetInteger},
    {"fmi2GetBoolean", ME2_GET, CS2_GET, r2_GetBoolean},
    {"fmi2GetString", ME2_GET, CS2_GET, r2_GetString},
    {"fmi2SetReal", B(S_INST) | B(S_INIT) | B(S_EVENT) | B(S_CT),
     B(S_INST) | B(S_INIT) | B(S_STEP), r2_SetReal},
    {"fmi2SetInteger", B(S_INST) | B(S_INIT) | B(S_EVENT), B(S_INST) | B(S_INIT) | B(S_STEP),
     r2_SetInteger},
    {"fmi2SetBoolean", B(S_INST) | B(S_INIT) | B(S_EVENT), B(S_INST) | B(S_INIT) | B(S_STEP),
     r2_SetBoolean},
    {"fmi2SetString", B(S_INST) | B(S_INIT) | B(S_EVENT), B(S_INST) | B(S_INIT) | B(S_STEP),
     r2_SetString},
    {"fmi2GetFMUstate", ME2_LIVE, CS2_LIVE, r_GetFMUState},
    {"fmi2SetFMUstate", ME2_LIVE, CS2_LIVE, r_SetFMUState},
    {"fmi2FreeFMUstate", ME2_LIVE, CS2_LIVE, r_FreeFMUState},
    {"fmi2SerializedFMUstateSize", ME2_LIVE, CS2_LIVE, r_SerializedFMUStateSize},
    {"fmi2SerializeFMUstate", ME2_LIVE, CS2_LIVE, r_SerializeFMUState},
    {"fmi2DeSerializeFMUstate", ME2_LIVE, CS2_LIVE, r_DeserializeFMUState},
    /* masks with dd = 1 set in main: only with providesDirectionalDerivative = true */
    {"fmi2GetDirectionalDerivative", 0, 0, r2_GetDirectionalDerivative},
    {"fmi2EnterEventMode", B(S_EVENT) | B(S_CT), 0, r2_EnterEventMode},
    {"fmi2NewDiscreteStates", B(S_EVENT), 0, r2_NewDiscreteStates},
    {"fmi2EnterContinuousTimeMode", B(S_EVENT), 0, r2_EnterContinuousTimeMode},
    {"fmi2CompletedIntegratorStep", B(S_CT), 0, r2_CompletedIntegratorStep},
    /* condition 8: in Event Mode only for a pure discrete-time FMU (nx = 0, in main) */
    {"fmi2SetTime", B(S_CT), 0, r2_SetTime},
    {"fmi2SetContinuousStates", B(S_CT), 0, r2_SetContinuousStates},
    {"fmi2GetEventIndicators", ME2_GET, 0, r2_GetEventIndicators},
    {"fmi2GetContinuousStates", ME2_GET, 0, r2_GetContinuousStates},
    {"fmi2GetDerivatives", ME2_GET, 0, r2_GetDerivatives},
    {"fmi2GetNominalsOfContinuousStates", ME2_LIVE, 0, r2_GetNominalsOfContinuousStates},
    {"fmi2SetRealInputDerivatives", 0, B(S_INST) | B(S_INIT) | B(S_STEP),
     r2_SetRealInputDerivatives},
    {"fmi2GetRealOutputDerivatives", 0, B(S_STEP) | B(S_FAIL) | B(S_TERM) | B(S_ERR),
     r2_GetRealOutputDerivatives},
    {"fmi2DoStep", 0, B(S_STEP), r2_DoStep},
    {"fmi2CancelStep", 0, 0, r2_CancelStep}, /* stepInProgress only: never reached */
    {"fmi2GetStatus", 0, B(S_STEP) | B(S_FAIL) | B(S_TERM), r2_GetStatus},
    {"fmi2GetRealStatus", 0, B(S_STEP) | B(S_FAIL) | B(S_TERM), r2_GetRealStatus},
    {"fmi2GetIntegerStatus", 0, B(S_STEP) | B(S_FAIL) | B(S_TERM), r2_GetIntegerStatus},
    {"fmi2GetBooleanStatus", 0, B(S_STEP) | B(S_FAIL) | B(S_TERM), r2_GetBooleanStatus},
    {"fmi2GetStringStatus", 0, B(S_STEP) | B(S_FAIL) | B(S_TERM), r2_GetStringStatus},
};

/* FMI 3.0.2 section 2.3 (and 3.2.1, 4.2.1): "Allowed Function Calls" per state */
#define LIVE3 (B(S_INST) | B(S_INIT) | B(S_EVENT) | B(S_CT) | B(S_STEP) | B(S_TERM))
#define SET3 (B(S_INST) | B(S_INIT) | B(S_EVENT) | B(S_CT) | B(S_STEP))
#define ME3_STATES (B(S_INIT) | B(S_EVENT) | B(S_CT) | B(S_TERM))
static Fn fns3[] = {
    {"fmi3SetDebugLogging", LIVE3, LIVE3, r3_SetDebugLogging},
    {"fmi3EnterInitializationMode", B(S_INST), B(S_INST), r3_EnterInitializationMode},
    {"fmi3ExitInitializationMode", B(S_INIT), B(S_INIT), r3_ExitInitializationMode},
    /* CS: only with eventModeUsed = true, never here */
    {"fmi3EnterEventMode", B(S_CT), 0, r3_EnterEventMode},
    /* super state Initialized */
    {"fmi3Terminate", B(S_EVENT) | B(S_CT), B(S_STEP), r3_Terminate},
    {"fmi3Reset", LIVE3, LIVE3, r3_Reset},
    {"fmi3GetFloat64", LIVE3, LIVE3, r3_GetFloat64},
    {"fmi3SetFloat64", SET3, SET3, r3_SetFloat64},
#define OTHER_ROW(T) {"fmi3Get" #T, LIVE3, LIVE3, r3_Get##T}, {"fmi3Set" #T, SET3, SET3, r3_Set##T}
    OTHER_ROW(Float32), OTHER_ROW(Int8), OTHER_ROW(UInt8), OTHER_ROW(Int16),
    OTHER_ROW(UInt16), OTHER_ROW(Int32), OTHER_ROW(UInt32), OTHER_ROW(Int64),
    OTHER_ROW(UInt64), OTHER_ROW(Boolean), OTHER_ROW(String), OTHER_ROW(Binary),
#undef OTHER_ROW
    {"fmi3GetClock", B(S_EVENT), B(S_EVENT), r3_GetClock},
    {"fmi3SetClock", B(S_EVENT), B(S_EVENT), r3_SetClock},
    {"fmi3GetIntervalDecimal", B(S_INIT) | B(S_EVENT), B(S_INIT) | B(S_EVENT),
     r3_GetIntervalDecimal},
    {"fmi3GetIntervalFraction", B(S_INIT) | B(S_EVENT), B(S_INIT) | B(S_EVENT),
     r3_GetIntervalFraction},
    {"fmi3GetShiftDecimal", B(S_INIT), B(S_INIT), r3_GetShiftDecimal},
    {"fmi3GetShiftFraction", B(S_INIT), B(S_INIT), r3_GetShiftFraction},
    {"fmi3SetIntervalDecimal", B(S_INIT), B(S_INIT), r3_SetIntervalDecimal},
    {"fmi3SetIntervalFraction", B(S_INIT), B(S_INIT), r3_SetIntervalFraction},
    {"fmi3SetShiftDecimal", B(S_INIT), B(S_INIT), r3_SetShiftDecimal},
    {"fmi3SetShiftFraction", B(S_INIT), B(S_INIT), r3_SetShiftFraction},
    /* Scheduled Execution only */
    {"fmi3ActivateModelPartition", 0, 0, r3_ActivateModelPartition},
    /* providesPerElementDependencies = false */
    {"fmi3GetNumberOfVariableDependencies", 0, 0, r3_GetNumberOfVariableDependencies},
    {"fmi3GetVariableDependencies", 0, 0, r3_GetVariableDependencies},
    /* super state FMU State Settable */
    {"fmi3GetFMUState", LIVE3, LIVE3, r_GetFMUState},
    {"fmi3SetFMUState", LIVE3, LIVE3, r_SetFMUState},
    {"fmi3FreeFMUState", LIVE3, LIVE3, r_FreeFMUState},
    {"fmi3SerializedFMUStateSize", LIVE3, LIVE3, r_SerializedFMUStateSize},
    {"fmi3SerializeFMUState", LIVE3, LIVE3, r_SerializeFMUState},
    {"fmi3DeserializeFMUState", LIVE3, LIVE3, r_DeserializeFMUState},
    /* masks with dd = 1 set in main: only with providesDirectionalDerivatives = true */
    {"fmi3GetDirectionalDerivative", 0, 0, r3_GetDirectionalDerivative},
    {"fmi3GetAdjointDerivative", 0, 0, r3_GetAdjointDerivative}, /* not provided */
    /* no structural parameters: "must not be called" */
    {"fmi3EnterConfigurationMode", 0, 0, r3_EnterConfigurationMode},
    {"fmi3ExitConfigurationMode", 0, 0, r3_ExitConfigurationMode},
    {"fmi3EvaluateDiscreteStates", 0, 0, r3_EvaluateDiscreteStates}, /* not provided */
    {"fmi3UpdateDiscreteStates", B(S_EVENT), B(S_EVENT), r3_UpdateDiscreteStates},
    {"fmi3EnterContinuousTimeMode", B(S_EVENT), 0, r3_EnterContinuousTimeMode},
    {"fmi3CompletedIntegratorStep", B(S_CT), 0, r3_CompletedIntegratorStep},
    {"fmi3SetTime", B(S_CT), 0, r3_SetTime},
    {"fmi3SetContinuousStates", B(S_CT), 0, r3_SetContinuousStates},
    {"fmi3GetContinuousStateDerivatives", ME3_STATES, 0, r3_GetContinuousStateDerivatives},
    {"fmi3GetEventIndicators", ME3_STATES, 0, r3_GetEventIndicators},
    {"fmi3GetContinuousStates", ME3_STATES, 0, r3_GetContinuousStates},
    {"fmi3GetNominalsOfContinuousStates", ME3_STATES, 0, r3_GetNominalsOfContinuousStates},
    {"fmi3GetNumberOfEventIndicators", B(S_INST) | B(S_EVENT), 0,
     r3_GetNumberOfEventIndicators},
    {"fmi3GetNumberOfContinuousStates", B(S_INST) | B(S_EVENT), 0,
     r3_GetNumberOfContinuousStates},
    {"fmi3EnterStepMode", 0, B(S_EVENT), r3_EnterStepMode},
    {"fmi3GetOutputDerivatives", 0, B(S_STEP) | B(S_TERM), r3_GetOutputDerivatives},
    {"fmi3DoStep", 0, B(S_STEP), r3_DoStep},
};

/* ------------------------------------------------------------------------
 * Instantiation and the end of a sequence
 * ------------------------------------------------------------------------ */

/* extra rows of the counts: instantiation with wrong arguments, the final frees */
enum { X_BAD_INSTANTIATE, X_FREE_AT_END, N_EXTRA };
static const char *extra_names[2][N_EXTRA] = {
    {"fmi2Instantiate(bad)", "fmi2FreeFMUstate(end)"},
    {"fmi3Instantiate(bad)", "fmi3FreeFMUState(end)"}};

static void *instantiate(int logging_on) {
    if (opt.fmi == 2) {
        return f2.Instantiate("harness", opt.cs ? fmi2CoSimulation : fmi2ModelExchange,
                              opt.token, NULL, &callbacks2, fmi2False, logging_on);
    }
    if (opt.cs) {
        return f3.InstantiateCoSimulation("harness", opt.token, NULL, fmi3False, logging_on,
                                          fmi3False, chance(50), NULL, 0, NULL, logger3, NULL);
    }
    return f3.InstantiateModelExchange("harness", opt.token, NULL, fmi3False, logging_on, NULL,
                                       logger3);
}

static void free_instance(void *c) {
    if (opt.fmi == 2) {
        f2.FreeInstance(c);
    } else {
        f3.FreeInstance(c);
    }
}

/* Instantiation must fail (return NULL) for a wrong token or a wrong option. */
static void bad_instantiation(void) {
    void *c = NULL;
    const int r = rnd(3);
    const char *what;
    if (opt.fmi == 2) {
        if (r == 0) {
            what = "fmuGUID of another FMU";
            c = f2.Instantiate("harness", opt.cs ? fmi2CoSimulation : fmi2ModelExchange,
                               "{00000000-0000-0000-0000-000000000000}", NULL, &callbacks2,
                               fmi2False, fmi2True);
        } else if (r == 1) {
            what = "fmuType neither ME nor CS";
            c = f2.Instantiate("harness", (fmi2Type)7, opt.token, NULL, &callbacks2, fmi2False,
                               fmi2True);
        } else {
            what = "functions NULL";
            c = f2.Instantiate("harness", opt.cs ? fmi2CoSimulation : fmi2ModelExchange,
                               opt.token, NULL, NULL, fmi2False, fmi2True);
        }
    } else if (r == 0 || !opt.cs) {
        what = "instantiationToken of another FMU";
        c = opt.cs ? f3.InstantiateCoSimulation("harness", "{0}", NULL, fmi3False, fmi3True,
                                                fmi3False, fmi3False, NULL, 0, NULL, logger3,
                                                NULL)
                   : f3.InstantiateModelExchange("harness", "{0}", NULL, fmi3False, fmi3True,
                                                 NULL, logger3);
    } else {
        what = "eventModeUsed = true with hasEventMode = false";
        c = f3.InstantiateCoSimulation("harness", opt.token, NULL, fmi3False, fmi3True,
                                       fmi3True, fmi3False, NULL, 0, NULL, logger3, NULL);
    }
    counts[n_fns + X_BAD_INSTANTIATE][K_BADARG][c != NULL]++;
    n_calls++;
    if (c != NULL) {
        printf("mismatch %ld 0 instantiation accepted: %s\n", current_sequence, what);
        n_mismatches++;
        free_instance(c);
    }
}

static void end_sequence(Ctx *x) {
    if (x->m.state != S_FATAL) {
        for (int k = 0; k < N_SLOTS; k++) {
            if (x->slot[k] != NULL) {
                const int s = fmu_free_state(x->c, &x->slot[k]);
                counts[n_fns + X_FREE_AT_END][K_LEGAL][accepted(s)]++;
                n_calls++;
                if (!accepted(s)) {
                    printf("mismatch %ld %ld final FreeFMUState returned %d in %s\n",
                           current_sequence, current_call, s, state_names[x->m.state]);
                    n_mismatches++;
                }
            }
        }
    }
    /* After Fatal the standards allow no call at all; the instance is freed anyway
     * so that the leak check sees only the FMU's own leaks. */
    free_instance(x->c);
    n_calls++;
    free(x->serial);
}

/* ------------------------------------------------------------------------
 * One sequence
 * ------------------------------------------------------------------------ */

/* Calls that lead on from each state (by name; the oracle's table decides legality). */
static const char *const progress_names[N_STATES][6] = {
    [S_INST] = {"fmi2SetupExperiment", "fmi2EnterInitializationMode",
                "fmi3EnterInitializationMode"},
    [S_INIT] = {"fmi2ExitInitializationMode", "fmi3ExitInitializationMode", "fmi2SetReal",
                "fmi3SetFloat64"},
    [S_EVENT] = {"fmi2EnterContinuousTimeMode", "fmi3EnterContinuousTimeMode",
                 "fmi2NewDiscreteStates", "fmi3UpdateDiscreteStates"},
    [S_CT] = {"fmi2SetTime", "fmi3SetTime", "fmi2SetContinuousStates",
              "fmi3SetContinuousStates", "fmi2EnterEventMode", "fmi3EnterEventMode"},
    [S_STEP] = {"fmi2DoStep", "fmi3DoStep", "fmi2SetReal", "fmi3SetFloat64"},
    [S_FAIL] = {"fmi2Reset", "fmi2SetFMUstate", "fmi2Terminate"},
    [S_TERM] = {"fmi2Reset", "fmi3Reset"},
    [S_ERR] = {"fmi2Reset", "fmi2SetFMUstate"},
};
static int progress[N_STATES][6], n_progress[N_STATES];

static void find_progress(void) {
    for (int s = 0; s < N_STATES; s++) {
        for (int k = 0; k < 6 && progress_names[s][k] != NULL; k++) {
            for (int i = 0; i < n_fns; i++) {
                if (strcmp(fns[i].name, progress_names[s][k]) == 0) {
                    progress[s][n_progress[s]++] = i;
                }
            }
        }
    }
}

/* Functions for variable types and clocks the FMU has none of: a test of their own
 * each, so picked less often among the legal calls, where they would mostly end the
 * run with an error. */
static int rare[MAX_FNS];
static void find_rare(void) {
    static const char *const parts[] = {"Integer", "Boolean", "String", "Int8", "Int16",
                                        "Int32", "Int64", "Float32", "Binary", "Clock",
                                        "Interval", "Shift"};
    for (int i = 0; i < n_fns; i++) {
        for (size_t k = 0; k < sizeof parts / sizeof parts[0]; k++) {
            if (strstr(fns[i].name, parts[k]) != NULL) {
                rare[i] = 1;
            }
        }
    }
}

/* Whether function i has the FMU state (or serialized state) it needs. */
static int has_state_for(const Ctx *x, int i) {
    const char *name = fns[i].name;
    if (strstr(name, "eserializ") != NULL || strstr(name, "eSerializ") != NULL) {
        return x->serial != NULL;
    }
    if (strstr(name, "SetFMU") != NULL || strstr(name, "Serializ") != NULL) {
        for (int k = 0; k < N_SLOTS; k++) {
            if (x->slot[k] != NULL) {
                return 1;
            }
        }
        return 0;
    }
    return 1;
}

static int valid_status(int s) {
    return s >= ST_OK && s <= ST_FATAL; /* fmi2Pending: doStep is never asynchronous */
}

static void run_sequence(long index) {
    rng_state = opt.seed ^ (0x632BE59BD9B4E019ull * (uint64_t)(index + 1));
    current_sequence = index;
    current_call = 0;
    if (chance(5)) {
        bad_instantiation();
    }
    if (chance(3)) {
        free_instance(NULL); /* ignored by both standards */
        n_calls++;
    }
    Ctx x;
    memset(&x, 0, sizeof x);
    x.c = instantiate(chance(50));
    n_calls++;
    if (x.c == NULL) {
        printf("mismatch %ld 0 instantiation failed\n", index);
        n_mismatches++;
        return;
    }
    restart_model(&x);
    wild = chance(50);
    const long n = 1 + rnd((int)opt.calls);
    for (current_call = 1; current_call <= n; current_call++) {
        /* 35 % of the calls move on in the state machine (so that the sequences get
         * deep into it and out of error again), the others are among those legal now
         * or, in a wild sequence 20 % and else 3 %, among all functions. */
        int legal_now[MAX_FNS], n_legal = 0;
        for (int j = 0; j < n_fns; j++) {
            if (legal_in(&fns[j], x.m.state)) {
                legal_now[n_legal++] = j;
            }
        }
        const int r = rnd(100);
        int i = rnd(n_fns);
        if (r < 35 && n_progress[x.m.state] > 0) {
            i = progress[x.m.state][rnd(n_progress[x.m.state])];
        } else if (r < (wild ? 80 : 97) && n_legal > 0) {
            i = legal_now[rnd(n_legal)];
            for (int again = 0; again < 20 && (rare[i] || (!wild && !has_state_for(&x, i))) &&
                                !chance(5);
                 again++) {
                i = legal_now[rnd(n_legal)];
            }
        }
        const Fn *f = &fns[i];
        const int before = x.m.state;
        Call call = {legal_in(f, before) ? K_LEGAL : K_ILLEGAL, "illegal in this state"};
        if (call.kind == K_LEGAL) {
            call.note = "";
        }
        current_fn = f->name;
        const int s = f->run(&x, &call);
        n_calls++;
        if (opt.trace) {
            printf("trace %ld %ld %s in %s: %s -> %d\n", index, current_call, f->name,
                   state_names[before], kind_names[call.kind], s);
        }
        if (!valid_status(s)) {
            printf("mismatch %ld %ld %s in %s: status %d is no valid status\n", index,
                   current_call, f->name, state_names[before], s);
            n_mismatches++;
            break;
        }
        counts[i][call.kind][accepted(s)]++;
        if ((call.kind == K_ILLEGAL || call.kind == K_BADARG) && s != ST_ERROR) {
            printf("mismatch %ld %ld %s in %s: %s (%s) returned %d, expected Error (3)\n",
                   index, current_call, f->name, state_names[before], kind_names[call.kind],
                   call.note, s);
            n_mismatches++;
            break;
        }
        if (call.kind == K_LEGAL && s >= ST_ERROR) {
            refused_legal[i][before]++;
            if (n_refused_printed < 40) {
                printf("refused %ld %ld %s in %s returned %d\n", index, current_call,
                       f->name, state_names[before], s);
                n_refused_printed++;
            }
        }
        if (s == ST_ERROR) {
            x.m.state = opt.fmi == 2 ? S_ERR : S_TERM; /* FMI 2.0.5 2.1.3; FMI 3 2.3.1 */
            x.set_since_step = 0;
        } else if (s == ST_FATAL) {
            x.m.state = S_FATAL;
            break;
        }
    }
    end_sequence(&x);
}

/* ------------------------------------------------------------------------
 * Arguments
 * ------------------------------------------------------------------------ */

static void usage(const char *why) {
    fprintf(stderr, "call_sequence: %s (see the comment at the top of call_sequence.c)\n",
            why);
    exit(2);
}

static int state_index(const char *name) {
    for (int s = 0; s < N_STATES; s++) {
        if (strcmp(state_names[s], name) == 0) {
            return s;
        }
    }
    usage("flip: unknown state");
    return -1;
}

static void parse_var(const char *spec, int bad) {
    if (opt.n_vars == MAX_VARS) {
        usage("too many var=");
    }
    Var *v = &opt.vars[opt.n_vars++];
    memset(v, 0, sizeof *v);
    if (bad) {
        v->vr = (unsigned)strtoul(spec, NULL, 10);
        v->bad = 1;
        return;
    }
    char max[64];
    if (sscanf(spec, "%u:%c:%c:%c:%d:%d:%d:%lf:%63s", &v->vr, &v->causality, &v->variability,
               &v->initial, &v->has_start, &v->is_state, &v->initial_unknown, &v->value,
               max) != 9) {
        usage("var=VR:CAUSALITY:VARIABILITY:INITIAL:HAS_START:IS_STATE:INITIAL_UNKNOWN:VALUE:MAX");
    }
    v->has_max = strcmp(max, "-") != 0;
    v->max = v->has_max ? strtod(max, NULL) : 0.0;
}

int main(int argc, char **argv) {
    for (int a = 1; a < argc; a++) {
        char *eq = strchr(argv[a], '=');
        if (eq == NULL) {
            usage("arguments are KEY=VALUE");
        }
        *eq = '\0';
        const char *k = argv[a], *v = eq + 1;
        if (strcmp(k, "fmi") == 0) opt.fmi = atoi(v);
        else if (strcmp(k, "iface") == 0) opt.cs = strcmp(v, "cs") == 0;
        else if (strcmp(k, "lib") == 0) opt.lib = v;
        else if (strcmp(k, "token") == 0) opt.token = v;
        else if (strcmp(k, "category") == 0) opt.category = v;
        else if (strcmp(k, "sequences") == 0) opt.sequences = atol(v);
        else if (strcmp(k, "calls") == 0) opt.calls = atol(v);
        else if (strcmp(k, "seed") == 0) opt.seed = strtoull(v, NULL, 10);
        else if (strcmp(k, "only") == 0) opt.only = atol(v);
        else if (strcmp(k, "trace") == 0) opt.trace = atoi(v);
        else if (strcmp(k, "nx") == 0) opt.nx = atoi(v);
        else if (strcmp(k, "nz") == 0) opt.nz = atoi(v);
        else if (strcmp(k, "dd") == 0) opt.dd = atoi(v);
        else if (strcmp(k, "der") == 0) opt.der = (unsigned)strtoul(v, NULL, 10);
        else if (strcmp(k, "state") == 0) opt.state = (unsigned)strtoul(v, NULL, 10);
        else if (strcmp(k, "var") == 0) parse_var(v, 0);
        else if (strcmp(k, "bad") == 0) parse_var(v, 1);
        else if (strcmp(k, "flip") == 0) {
            char *colon = strchr(eq + 1, ':');
            if (colon == NULL || opt.n_flips == MAX_FLIPS) {
                usage("flip=FUNCTION:STATE");
            }
            *colon = '\0';
            opt.flips[opt.n_flips].fn = v;
            opt.flips[opt.n_flips++].state = state_index(colon + 1);
        } else if (strcmp(k, "tolerate") == 0) {
            char *c1 = strchr(eq + 1, ':');
            char *c2 = c1 != NULL ? strchr(c1 + 1, ':') : NULL;
            if (c2 == NULL || c2[1] == '\0' || opt.n_tolerate == MAX_FLIPS) {
                usage("tolerate=FUNCTION:STATE:CAUSALITY");
            }
            *c1 = *c2 = '\0';
            opt.tolerate[opt.n_tolerate].fn = v;
            opt.tolerate[opt.n_tolerate].state = state_index(c1 + 1);
            opt.tolerate[opt.n_tolerate++].causality = c2[1];
        } else usage("unknown key");
    }
    if ((opt.fmi != 2 && opt.fmi != 3) || opt.lib == NULL || opt.token == NULL ||
        opt.category == NULL || opt.sequences <= 0 || opt.calls <= 0 || opt.n_vars == 0 ||
        !opt.vars[opt.n_vars - 1].bad || opt.nx < 0 || opt.nx > 64 || opt.nz < 0 ||
        opt.nz > 64) {
        usage("missing or invalid arguments (the last var must be bad=)");
    }
    lib = dlopen(opt.lib, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        return 3;
    }
    if (opt.fmi == 2) {
        load2();
        fns = fns2;
        n_fns = (int)(sizeof fns2 / sizeof fns2[0]);
    } else {
        load3();
        fns = fns3;
        n_fns = (int)(sizeof fns3 / sizeof fns3[0]);
    }
    for (int i = 0; i < n_fns; i++) {
        if (opt.dd && strstr(fns[i].name, "GetDirectionalDerivative") != NULL) {
            /* FMI 2 tables; FMI 3 Initialization, Event, Continuous-Time, Step Mode and
             * Terminated */
            const unsigned states = B(S_INIT) | B(S_EVENT) | B(S_CT) | B(S_STEP) | B(S_FAIL) |
                                    B(S_TERM) | (opt.fmi == 2 ? B(S_ERR) : 0u);
            fns[i].me = fns[i].cs = states;
        }
        if (opt.fmi == 2 && opt.nx == 0 && strcmp(fns[i].name, "fmi2SetTime") == 0) {
            fns[i].me |= B(S_EVENT); /* condition 8: a pure discrete-time FMU */
        }
    }
    find_progress();
    find_rare();
    if (n_fns + N_EXTRA > MAX_FNS) {
        usage("too many functions");
    }
    for (long k = 0; k < opt.sequences; k++) {
        if (opt.only < 0 || opt.only == k) {
            run_sequence(k);
        }
    }
    printf("calls %ld\n", n_calls);
    printf("log_messages %ld\n", n_log_messages);
    for (int i = 0; i < n_fns + N_EXTRA; i++) {
        const char *name = i < n_fns ? fns[i].name : extra_names[opt.fmi - 2][i - n_fns];
        for (int k = 0; k < N_KINDS; k++) {
            if (counts[i][k][0] + counts[i][k][1] > 0) {
                printf("count %s %s %ld %ld\n", name, kind_names[k], counts[i][k][1],
                       counts[i][k][0]);
            }
        }
    }
    for (int i = 0; i < n_fns; i++) {
        for (int k = 0; k < N_STATES; k++) {
            if (refused_legal[i][k] > 0) {
                printf("refused_legal %s %s %ld\n", fns[i].name, state_names[k],
                       refused_legal[i][k]);
            }
        }
    }
    printf("mismatches %ld\n", n_mismatches);
    dlclose(lib);
    return n_mismatches == 0 ? 0 : 1;
}
