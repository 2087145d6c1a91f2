/* The part of an FMU instance that does not depend on the FMI version: the variables,
 * the state machine, the calls' checks and the Co-Simulation integrator. */
#ifndef PLANT_CORE_H
#define PLANT_CORE_H

#include "model.h"

typedef enum {
    ST_INSTANTIATED,
    ST_INITIALIZATION,
    ST_EVENT,
    ST_CONTINUOUS,
    ST_STEP,        /* Co-Simulation: between doStep calls */
    ST_TERMINATED,
    ST_ERROR,
} CoreState;

/* The status codes are the same numbers in FMI 2.0 and FMI 3.0. */
enum { S_OK = 0, S_WARNING = 1, S_DISCARD = 2, S_ERROR = 3, S_FATAL = 4 };

typedef struct Core Core;
typedef void (*CoreLog)(Core *c, int status, const char *category, const char *message);

struct Core {
    Model m;
    CoreState state;
    int co_simulation;
    int dirty;            /* model_eval is due before the next read */
    int logging_on;
    CoreLog log;          /* forwards to the host's logger ("%s" with the message) */
    void *host;           /* the glue's own data (callbacks, environment)            */
    char name[128];
};

void core_init(Core *c, const char *name, int co_simulation, CoreLog log, void *host, int logging_on);
void core_reset(Core *c);
/* Logs a formatted message with the given status (status >= warning always, others when logging is on). */
void core_logf(Core *c, int status, const char *category, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
/* S_OK when the call `fn` is allowed in the current state; S_ERROR (logged) otherwise.
 * `allowed` is a bit set of (1 << CoreState). */
int core_allowed(Core *c, const char *fn, unsigned allowed);
#define IN(s) (1u << (s))

int core_get(Core *c, const char *fn, const unsigned *vr, size_t n, double *values);
int core_set(Core *c, const char *fn, const unsigned *vr, size_t n, const double *values);
int core_enter_initialization(Core *c, double start_time);
int core_exit_initialization(Core *c);

/* Model Exchange */
int core_set_time(Core *c, double t);
int core_set_states(Core *c, const double *x, size_t n);
int core_get_states(Core *c, double *x, size_t n);
int core_get_derivatives(Core *c, double *dx, size_t n);
int core_get_indicators(Core *c, double *z, size_t n);
int core_get_nominals(Core *c, double *x, size_t n);
int core_update_discrete(Core *c, int *states_changed, int *terminate, int *next_defined, double *next_time);
int core_completed_step(Core *c, int *enter_event_mode, int *terminate);

/* Co-Simulation: integrates from t to t + h with the inputs held (classical RK4 substeps of
 * the parameter CS_STEP_VR, cut at time events; state events located by bisection). */
int core_do_step(Core *c, double t, double h, int *terminate, double *last_time);

#endif
