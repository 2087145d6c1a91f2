/* StickSlipStage: a carriage with stiction and Coulomb friction (stuck or sliding is a
 * discrete state), a force amplifier lag, a sampled position sensor held on its own
 * grid, and a crash limit.
 *
 *   tau F'  = F_cmd - F                                  (always)
 *   sliding in direction s = +-1:   x' = v,  m v' = F - c v - F_c s
 *   stuck:                          x' = 0,  v' = 0  (v = 0)
 *
 * Events:
 *   state events  z_slide     = s v          sliding -> v = 0; stuck when |F| < F_s, else
 *                                            sliding in the direction of F
 *                 z_break_pos = F_s - F      stuck -> sliding forward  (F reaches +F_s)
 *                 z_break_neg = F_s + F      stuck -> sliding backward (F reaches -F_s)
 *                 (an indicator of the other mode is the constant 1)
 *   time events   x_meas_mm = 1000 x at t_phase + k T_sample, held in between
 *   step event    |x| > x_crash: completedIntegratorStep asks for an event, at which the
 *                 plant sets terminateSimulation with a message
 */
#include <math.h>
#include <stdio.h>

#include "model.h"

#define V(name) (m->v[VR_##name])

const char *model_check(const Model *m, char *buf, size_t n) {
    static const struct { int vr; const char *range; } positive[] = {
        {VR_m_kg, "> 0 kg"}, {VR_tau_amp_s, "> 0 s"}, {VR_T_sample_s, "> 0 s"},
        {VR_x_crash_mm, "> 0 mm"}, {VR_h_int_s, "> 0 s"},
    };
    for (size_t i = 0; i < sizeof positive / sizeof positive[0]; i++)
        if (!(m->v[positive[i].vr] > 0.0)) {
            snprintf(buf, n, "%s = %g; expected %s", VAR_NAME[positive[i].vr], m->v[positive[i].vr], positive[i].range);
            return buf;
        }
    if (!(V(c_visc_Ns_per_m) >= 0.0)) {
        snprintf(buf, n, "c_visc_Ns_per_m = %g; expected >= 0 N s/m", V(c_visc_Ns_per_m));
        return buf;
    }
    if (!(V(F_coulomb_N) >= 0.0 && V(F_static_N) >= V(F_coulomb_N))) {
        snprintf(buf, n, "F_coulomb_N = %g, F_static_N = %g; expected 0 <= F_coulomb_N <= F_static_N",
                 V(F_coulomb_N), V(F_static_N));
        return buf;
    }
    if (!(V(t_phase_s) >= 0.0 && V(t_phase_s) < V(T_sample_s))) {
        snprintf(buf, n, "t_phase_s = %g; expected 0 <= t_phase_s < T_sample_s = %g", V(t_phase_s), V(T_sample_s));
        return buf;
    }
    return NULL;
}

/* Stuck or sliding at zero velocity, from the force. */
static void from_rest(Model *m) {
    V(v_m_s) = 0.0;
    if (V(F_N) >= V(F_static_N)) V(mode) = 1.0;
    else if (V(F_N) <= -V(F_static_N)) V(mode) = -1.0;
    else V(mode) = 0.0;
}

static void sample(Model *m) {
    V(x_meas_mm) = 1e3 * V(x_m);
    V(k_sample) += 1.0;
    m->next_event = V(t_phase_s) + V(k_sample) * V(T_sample_s);
}

static int crashed(const Model *m) { return fabs(V(x_m)) * 1e3 > V(x_crash_mm); }

void model_start(Model *m) {
    if (V(v_m_s) > 0.0) V(mode) = 1.0;
    else if (V(v_m_s) < 0.0) V(mode) = -1.0;
    else from_rest(m);
    /* The first sample at or after the start time; the reading holds x(start) until then. */
    V(x_meas_mm) = 1e3 * V(x_m);
    V(k_sample) = ceil((m->time - V(t_phase_s)) / V(T_sample_s) - 1e-9);
    if (V(k_sample) < 0.0) V(k_sample) = 0.0;
    m->next_event = V(t_phase_s) + V(k_sample) * V(T_sample_s);
    if (m->time >= m->next_event - TIME_EVENT_EPS) sample(m);
}

void model_eval(Model *m) {
    const double s = V(mode);
    V(der_F_N) = (V(F_cmd_N) - V(F_N)) / V(tau_amp_s);
    if (s != 0.0) {
        V(der_x_m) = V(v_m_s);
        V(der_v_m_s) = (V(F_N) - V(c_visc_Ns_per_m) * V(v_m_s) - V(F_coulomb_N) * s) / V(m_kg);
        V(z_slide) = s * V(v_m_s);
        V(z_break_pos) = 1.0;
        V(z_break_neg) = 1.0;
    } else {
        V(der_x_m) = 0.0;
        V(der_v_m_s) = 0.0;
        V(z_slide) = 1.0;
        V(z_break_pos) = V(F_static_N) - V(F_N);
        V(z_break_neg) = V(F_static_N) + V(F_N);
    }
    V(x_mm) = 1e3 * V(x_m);
    V(v_mm_s) = 1e3 * V(v_m_s);
}

int model_event(Model *m) {
    int changed = 0;
    const double s = V(mode);
    if (s != 0.0 && s * V(v_m_s) <= 0.0) {
        from_rest(m);          /* the velocity reached zero: stick or reverse */
        changed = 1;
    } else if (s == 0.0 && fabs(V(F_N)) >= V(F_static_N)) {
        from_rest(m);          /* the force broke the stiction */
    }
    if (m->time >= m->next_event - TIME_EVENT_EPS) sample(m);
    if (crashed(m) && !m->terminate) {
        m->terminate = 1;
        snprintf(m->message, sizeof m->message, "the carriage is at x = %.6g mm, beyond the crash limit x_crash_mm = %g mm",
                 1e3 * V(x_m), V(x_crash_mm));
    }
    model_eval(m);
    return changed;
}

int model_step_done(Model *m) { return crashed(m); }
