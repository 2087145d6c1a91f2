/* StiffStage: a carriage driven through an amplifier lag, with a lightly damped flexible
 * mode above 1 kHz (a secondary mass on a spring-damper); the sensor is on the carriage.
 *
 *   tau F'      = kf i_cmd - F                        (amplifier lag; i_cmd in mA)
 *   m1 v1'      = F - c v1 - k (x1 - x2) - d (v1 - v2)
 *   m2 v2'      = k (x1 - x2) + d (v1 - v2)
 *   x1' = v1, x2' = v2
 *   k = mu w^2, d = 2 zeta w mu, mu = m1 m2 / (m1 + m2), w = 2 pi f_flex
 *
 * Outputs in mm: x_mm (the carriage, where the encoder is) and x_flex_mm. No events. */
#include <math.h>
#include <stdio.h>

#include "model.h"

#define V(name) (m->v[VR_##name])

const char *model_check(const Model *m, char *buf, size_t n) {
    static const struct { int vr; const char *range; } positive[] = {
        {VR_m_carriage_kg, "> 0 kg"}, {VR_m_flex_kg, "> 0 kg"}, {VR_tau_amp_s, "> 0 s"},
        {VR_f_flex_Hz, "> 0 Hz"}, {VR_h_int_s, "> 0 s"}, {VR_kf_N_per_A, "> 0 N/A"},
    };
    for (size_t i = 0; i < sizeof positive / sizeof positive[0]; i++)
        if (!(m->v[positive[i].vr] > 0.0)) {
            snprintf(buf, n, "%s = %g; expected %s", VAR_NAME[positive[i].vr], m->v[positive[i].vr], positive[i].range);
            return buf;
        }
    if (!(V(zeta_flex) >= 0.0)) { snprintf(buf, n, "zeta_flex = %g; expected >= 0", V(zeta_flex)); return buf; }
    if (!(V(c_visc_Ns_per_m) >= 0.0)) {
        snprintf(buf, n, "c_visc_Ns_per_m = %g; expected >= 0 N s/m", V(c_visc_Ns_per_m));
        return buf;
    }
    return NULL;
}

void model_start(Model *m) { m->next_event = INFINITY; }

void model_eval(Model *m) {
#ifdef SEGFAULT_ABOVE_ZETA
    /* A test build only (foreign_plants.build(..., segfault_above_zeta=...)): a binary that
     * crashes on a parameter value, as one the project did not build may. */
    if (V(zeta_flex) > SEGFAULT_ABOVE_ZETA) *(volatile int *)0 = 1;
#endif
    const double m1 = V(m_carriage_kg), m2 = V(m_flex_kg);
    const double w = 2.0 * M_PI * V(f_flex_Hz), mu = m1 * m2 / (m1 + m2);
    const double k = mu * w * w, d = 2.0 * V(zeta_flex) * w * mu;
    const double dx = V(x_m) - V(x_flex_m), dv = V(v_m_s) - V(v_flex_m_s);
    const double coupling = k * dx + d * dv;
    V(der_x_m) = V(v_m_s);
    V(der_v_m_s) = (V(F_N) - V(c_visc_Ns_per_m) * V(v_m_s) - coupling) / m1;
    V(der_x_flex_m) = V(v_flex_m_s);
    V(der_v_flex_m_s) = coupling / m2;
    V(der_F_N) = (V(kf_N_per_A) * 1e-3 * V(i_cmd_mA) - V(F_N)) / V(tau_amp_s);
    V(x_mm) = 1e3 * V(x_m);
    V(x_flex_mm) = 1e3 * V(x_flex_m);
}

int model_event(Model *m) { (void)m; return 0; }

int model_step_done(Model *m) { (void)m; return 0; }
