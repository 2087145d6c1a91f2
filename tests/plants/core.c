/* The FMI-version-independent part of a test plant's instance; see core.h. */
#include "core.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

static const char *const STATE_NAME[] = {
    "Instantiated", "InitializationMode", "EventMode", "ContinuousTimeMode",
    "StepMode", "Terminated", "Error",
};

void core_logf(Core *c, int status, const char *category, const char *fmt, ...) {
    char buf[512];
    va_list ap;
    if (!c->log || (status < S_WARNING && !c->logging_on)) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    c->log(c, status, category, buf);
}

static int fail(Core *c, const char *fn, const char *what) {
    core_logf(c, S_ERROR, "logStatusError", "%s: %s", fn, what);
    return S_ERROR;
}

void core_reset(Core *c) {
    memset(&c->m, 0, sizeof c->m);
    memcpy(c->m.v, VAR_START, sizeof c->m.v);
    c->m.next_event = INFINITY;
    c->state = ST_INSTANTIATED;
    c->dirty = 1;
}

void core_init(Core *c, const char *name, int co_simulation, CoreLog log, void *host, int logging_on) {
    memset(c, 0, sizeof *c);
    snprintf(c->name, sizeof c->name, "%s", name ? name : "");
    c->co_simulation = co_simulation;
    c->log = log;
    c->host = host;
    c->logging_on = logging_on;
    core_reset(c);
}

int core_allowed(Core *c, const char *fn, unsigned allowed) {
    if (allowed & IN(c->state)) return S_OK;
    core_logf(c, S_ERROR, "logStatusError", "%s is not allowed in %s", fn, STATE_NAME[c->state]);
    return S_ERROR;
}

static void refresh(Core *c) {
    if (c->dirty) {
        model_eval(&c->m);
        c->dirty = 0;
    }
}

int core_get(Core *c, const char *fn, const unsigned *vr, size_t n, double *values) {
    if (core_allowed(c, fn, ~IN(ST_ERROR))) return S_ERROR;
    if (n > 0 && (!vr || !values)) return fail(c, fn, "NULL value reference or value array");
    if (c->state != ST_INSTANTIATED) refresh(c);
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= NV) {
            core_logf(c, S_ERROR, "logStatusError", "%s: no variable of type Real/Float64 has value reference %u", fn, vr[i]);
            return S_ERROR;
        }
        values[i] = VAR_KIND[vr[i]] == KIND_TIME ? c->m.time : c->m.v[vr[i]];
    }
    return S_OK;
}

int core_set(Core *c, const char *fn, const unsigned *vr, size_t n, const double *values) {
    if (core_allowed(c, fn, ~(IN(ST_ERROR) | IN(ST_TERMINATED)))) return S_ERROR;
    if (n > 0 && (!vr || !values)) return fail(c, fn, "NULL value reference or value array");
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= NV) {
            core_logf(c, S_ERROR, "logStatusError", "%s: no variable of type Real/Float64 has value reference %u", fn, vr[i]);
            return S_ERROR;
        }
        const char *name = VAR_NAME[vr[i]];
        int kind = VAR_KIND[vr[i]];
        int before_run = c->state == ST_INSTANTIATED || c->state == ST_INITIALIZATION;
        if (kind == KIND_DERIVATIVE || kind == KIND_CALCULATED || kind == KIND_TIME) {
            core_logf(c, S_ERROR, "logStatusError", "%s: %s is calculated by the plant; it cannot be set", fn, name);
            return S_ERROR;
        }
        if ((kind == KIND_PARAMETER || kind == KIND_STATE) && !before_run) {
            core_logf(c, S_ERROR, "logStatusError",
                      "%s: %s can only be set before the end of initialization (now in %s)", fn, name,
                      STATE_NAME[c->state]);
            return S_ERROR;
        }
        if (!isfinite(values[i])) {
            core_logf(c, S_ERROR, "logStatusError", "%s: %s = %g is not finite", fn, name, values[i]);
            return S_ERROR;
        }
        c->m.v[vr[i]] = values[i];
    }
    c->dirty = 1;
    return S_OK;
}

int core_enter_initialization(Core *c, double start_time) {
    if (!isfinite(start_time)) return fail(c, "enterInitializationMode", "the start time is not finite");
    c->m.time = start_time;
    c->state = ST_INITIALIZATION;
    c->dirty = 1;
    return S_OK;
}

int core_exit_initialization(Core *c) {
    char buf[256];
    const char *bad = model_check(&c->m, buf, sizeof buf);
    if (bad) {
        core_logf(c, S_ERROR, "logStatusError", "exitInitializationMode: %s", bad);
        c->state = ST_ERROR;
        return S_ERROR;
    }
    model_start(&c->m);
    c->dirty = 1;
    refresh(c);
    c->state = c->co_simulation ? ST_STEP : ST_EVENT;
    return S_OK;
}

/* ---------------------------------------------------------------- Model Exchange */

int core_set_time(Core *c, double t) {
    if (!isfinite(t)) return fail(c, "setTime", "the time is not finite");
    c->m.time = t;
    c->dirty = 1;
    return S_OK;
}

static int check_nx(Core *c, const char *fn, const void *p, size_t n, size_t want) {
    if (n != want) {
        core_logf(c, S_ERROR, "logStatusError", "%s: %zu values; the plant has %zu", fn, n, want);
        return S_ERROR;
    }
    if (n > 0 && !p) return fail(c, fn, "NULL array");
    return S_OK;
}

int core_set_states(Core *c, const double *x, size_t n) {
    if (check_nx(c, "setContinuousStates", x, n, NX)) return S_ERROR;
    for (size_t i = 0; i < n; i++) {
        if (!isfinite(x[i])) {
            core_logf(c, S_ERROR, "logStatusError", "setContinuousStates: %s = %g is not finite",
                      VAR_NAME[STATE_VR[i]], x[i]);
            return S_ERROR;
        }
        c->m.v[STATE_VR[i]] = x[i];
    }
    c->dirty = 1;
    return S_OK;
}

int core_get_states(Core *c, double *x, size_t n) {
    if (check_nx(c, "getContinuousStates", x, n, NX)) return S_ERROR;
    for (size_t i = 0; i < n; i++) x[i] = c->m.v[STATE_VR[i]];
    return S_OK;
}

int core_get_derivatives(Core *c, double *dx, size_t n) {
    if (check_nx(c, "getDerivatives", dx, n, NX)) return S_ERROR;
    refresh(c);
    for (size_t i = 0; i < n; i++) dx[i] = c->m.v[DER_VR[i]];
    return S_OK;
}

int core_get_indicators(Core *c, double *z, size_t n) {
    if (check_nx(c, "getEventIndicators", z, n, NZ)) return S_ERROR;
    refresh(c);
    for (size_t i = 0; i < n; i++) z[i] = c->m.v[INDICATOR_VR[i]];
    return S_OK;
}

int core_get_nominals(Core *c, double *x, size_t n) {
    if (check_nx(c, "getNominalsOfContinuousStates", x, n, NX)) return S_ERROR;
    for (size_t i = 0; i < n; i++) x[i] = STATE_NOMINAL[i];
    return S_OK;
}

static void report_termination(Core *c) {
    core_logf(c, S_WARNING, "logStatusWarning", "terminateSimulation at t = %.17g s: %s", c->m.time,
              c->m.message[0] ? c->m.message : "(no reason given)");
}

int core_update_discrete(Core *c, int *states_changed, int *terminate, int *next_defined, double *next_time) {
    refresh(c);
    int changed = model_event(&c->m);
    c->dirty = 1;
    refresh(c);
    if (c->m.terminate) report_termination(c);
    *states_changed = changed;
    *terminate = c->m.terminate;
    *next_defined = isfinite(c->m.next_event);
    *next_time = *next_defined ? c->m.next_event : 0.0;
    return S_OK;
}

int core_completed_step(Core *c, int *enter_event_mode, int *terminate) {
    refresh(c);
    *enter_event_mode = model_step_done(&c->m);
    *terminate = 0;
    return S_OK;
}

/* ---------------------------------------------------------------- Co-Simulation */

static void put_states(Model *m, const double *x, double t) {
    for (int i = 0; i < NX; i++) m->v[STATE_VR[i]] = x[i];
    m->time = t;
}

/* One classical RK4 step of length h from (t, x0); leaves the model evaluated at the end
 * and returns the event indicators there. */
static void rk4(Model *m, const double *x0, double t, double h, double *x1, double *z1) {
    double k[4][NX], xs[NX];
    static const double a[4] = {0.0, 0.5, 0.5, 1.0};
    for (int s = 0; s < 4; s++) {
        for (int i = 0; i < NX; i++) xs[i] = s == 0 ? x0[i] : x0[i] + a[s] * h * k[s - 1][i];
        put_states(m, xs, t + a[s] * h);
        model_eval(m);
        for (int i = 0; i < NX; i++) k[s][i] = m->v[DER_VR[i]];
    }
    for (int i = 0; i < NX; i++) x1[i] = x0[i] + h / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]);
    put_states(m, x1, t + h);
    model_eval(m);
    for (int i = 0; i < NZ; i++) z1[i] = m->v[INDICATOR_VR[i]];
}

static int crossed(const double *z0, const double *z1) {
    for (int i = 0; i < NZ; i++)
        if ((z0[i] > 0.0 && z1[i] <= 0.0) || (z0[i] < 0.0 && z1[i] >= 0.0)) return 1;
    return 0;
}

int core_do_step(Core *c, double t, double h, int *terminate, double *last_time) {
    Model *m = &c->m;
    double x0[NX], x1[NX], z0[NZ + 1], z1[NZ + 1];
    const double hs = m->v[CS_STEP_VR];
    *terminate = 0;
    *last_time = m->time;
    if (!(h > 0.0) || !isfinite(h)) {
        core_logf(c, S_ERROR, "logStatusError", "doStep: communication step %g; expected a finite number > 0", h);
        return S_ERROR;
    }
    if (fabs(t - m->time) > 1e-9 * fmax(1.0, fabs(t))) {
        core_logf(c, S_ERROR, "logStatusError", "doStep: from t = %.17g s, but the plant is at t = %.17g s", t,
                  m->time);
        return S_ERROR;
    }
    const double t_end = t + h;
    m->time = t;
    while (m->time < t_end) {
        if (m->time >= m->next_event - TIME_EVENT_EPS) {
            model_event(m);  /* a time event at the start (an instant the last step ended on) */
            continue;
        }
        double target = t_end;
        int time_event = 0;
        if (m->next_event <= t_end + TIME_EVENT_EPS) {
            target = fmin(m->next_event, t_end);
            time_event = 1;
        }
        double step = target - m->time;
        int lands = 1;
        if (step > hs * (1.0 + 1e-9)) {
            step = hs;
            lands = 0;
        }
        model_eval(m);
        for (int i = 0; i < NX; i++) x0[i] = m->v[STATE_VR[i]];
        for (int i = 0; i < NZ; i++) z0[i] = m->v[INDICATOR_VR[i]];
        const double t0 = m->time;
        rk4(m, x0, t0, step, x1, z1);
        if (crossed(z0, z1)) {
            double lo = 0.0, hi = step;
            for (int it = 0; it < 200 && hi - lo > 1e-15 * fmax(1.0, fabs(t0)); it++) {
                double mid = 0.5 * (lo + hi);
                rk4(m, x0, t0, mid, x1, z1);
                if (crossed(z0, z1)) hi = mid; else lo = mid;
            }
            rk4(m, x0, t0, hi, x1, z1);  /* just after the crossing */
            model_event(m);
        } else {
            if (lands) put_states(m, x1, target);  /* exactly on the time event or the end */
            model_eval(m);
            if (time_event && lands) model_event(m);
        }
        if (model_step_done(m)) model_event(m);
        model_eval(m);
        if (m->terminate) {
            report_termination(c);
            *terminate = 1;
            *last_time = m->time;
            c->dirty = 1;
            return S_OK;
        }
    }
    m->time = t_end;
    if (m->time >= m->next_event - TIME_EVENT_EPS) model_event(m);  /* one at t_end: the outputs are after it */
    model_eval(m);
    c->dirty = 0;
    *last_time = t_end;
    return S_OK;
}
