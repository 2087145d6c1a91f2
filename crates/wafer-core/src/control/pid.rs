//! PID baseline (`docs/model.md` §4.4), series form, Tustin-discretised.
//!
//! ```text
//! C(s) = Kp (1 + w_i/s) (1 + s/w_d) / (1 + s/w_t)
//! w_c = 2 pi f_c,  w_d = w_c/4,  w_t = 4 w_c,  w_i = w_c/10
//! Kp from |C(j w_c) P(j w_c)| = 1,  P(s) = B_bar / (s (s - A_bar))   (nominal model)
//! ```
//!
//! Discretisation with `s = (2/T)(z-1)/(z+1)`, lead first, then the PI part:
//!
//! ```text
//! x_k = [(1 + c/w_d) e_k + (1 - c/w_d) e_{k-1} - (1 - c/w_t) x_{k-1}] / (1 + c/w_t),  c = 2/T
//! I_k = I_{k-1} + (w_i T / 2)(x_k + x_{k-1})
//! u_k = sat( Kp (x_k + I_k) + u_ff ),   u_ff = (r'' - A_bar r') / B_bar  (optional, off by default)
//! ```
//!
//! with `e = r - p_meas`. Anti-windup by conditional integration: when the output saturates
//! and the integrator would drive it further into saturation, `I` keeps its previous value.

use super::{
    check_command, check_sample, require_positive, Command, CommonParams, Controller, ParamError, Sample,
    StepError,
};
#[cfg(not(feature = "std"))]
use crate::math::Float;
use alloc::{format, string::String};
use core::f64::consts::PI;
use nalgebra::Complex;
use serde::{Deserialize, Serialize};

/// PID parameters. Defaults: f_c = 30 Hz, feedback only.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PidParams {
    /// Shared sample period, nominal model and current limit.
    pub common: CommonParams,
    /// Crossover frequency f_c [Hz] (default 30), below the Nyquist frequency 1/(2T).
    pub crossover_frequency: f64,
    /// Adds the acceleration feedforward (r'' - A_bar r')/B_bar (default false).
    pub feedforward: bool,
}

impl Default for PidParams {
    fn default() -> Self {
        PidParams { common: CommonParams::default(), crossover_frequency: 30.0, feedforward: false }
    }
}

impl PidParams {
    /// `docs/model.md` §4.9: the common checks, and 0 < f_c < 1/(2T).
    pub fn validate(&self) -> Result<(), ParamError> {
        self.common.validate()?;
        require_positive("pid_crossover_frequency", self.crossover_frequency)?;
        let nyquist = 0.5 / self.common.sample_period;
        if self.crossover_frequency >= nyquist {
            return Err(ParamError {
                name: "pid_crossover_frequency",
                value: self.crossover_frequency,
                expected: format!("in (0, {nyquist}) Hz (below the Nyquist frequency 1/(2 sample_period))"),
            });
        }
        Ok(())
    }

    /// Corner frequencies `(w_c, w_i, w_d, w_t)` in rad/s.
    pub fn corners(&self) -> (f64, f64, f64, f64) {
        let wc = 2.0 * PI * self.crossover_frequency;
        (wc, wc / 10.0, wc / 4.0, 4.0 * wc)
    }

    /// |C(j w) / Kp|: the magnitude of the controller without its gain.
    pub fn shape_magnitude(&self, w: f64) -> f64 {
        let (_, wi, wd, wt) = self.corners();
        let pi_part = (1.0 + (wi / w).powi(2)).sqrt();
        let lead = (1.0 + (w / wd).powi(2)).sqrt() / (1.0 + (w / wt).powi(2)).sqrt();
        pi_part * lead
    }

    /// |P(j w)| of the nominal model P(s) = B_bar / (s (s - A_bar)).
    pub fn plant_magnitude(&self, w: f64) -> f64 {
        let a = self.common.a_nominal;
        self.common.b_nominal.abs() / (w * (w * w + a * a).sqrt())
    }

    /// The gain Kp [A/m] that puts the crossover of C P at w_c.
    pub fn kp(&self) -> f64 {
        let (wc, ..) = self.corners();
        1.0 / (self.shape_magnitude(wc) * self.plant_magnitude(wc))
    }

    /// Loop transfer L(j w) = C(e^{j w T}) P(j w) e^{-j w delay T} of the design: the
    /// Tustin-discretised controller, the nominal plant, and `delay` sample periods of
    /// dead time (1.5 for the computational delay plus the zero-order hold).
    pub fn loop_response(&self, w: f64, delay: f64) -> Complex<f64> {
        let t = self.common.sample_period;
        let (_, wi, wd, wt) = self.corners();
        let z = Complex::from_polar(1.0, w * t);
        let s = (z - 1.0) / (z + 1.0) * (2.0 / t);
        let c = (Complex::new(1.0, 0.0) + wi / s) * (s / wd + 1.0) / (s / wt + 1.0) * self.kp();
        let jw = Complex::new(0.0, w);
        let p = self.common.b_nominal / (jw * (jw - self.common.a_nominal));
        c * p * Complex::from_polar(1.0, -w * delay * t)
    }

    /// Phase margin [deg] of [`PidParams::loop_response`] at its first crossover of
    /// |L| = 1 below the Nyquist frequency, `None` when |L| does not cross 1 there.
    pub fn phase_margin(&self, delay: f64) -> Option<f64> {
        let nyquist = core::f64::consts::PI / self.common.sample_period;
        let mag = |w: f64| self.loop_response(w, delay).norm();
        // |L| falls from the integrator's +inf; scan on a log grid, then bisect.
        let (mut lo, mut hi) = (None, None);
        let n = 4000;
        let mut prev = 1e-2 * nyquist / 1e3;
        for k in 1..=n {
            let w = prev * (nyquist / prev).powf(1.0 / f64::from(n - k + 1));
            if mag(prev) >= 1.0 && mag(w) < 1.0 {
                lo = Some(prev);
                hi = Some(w);
                break;
            }
            prev = w;
        }
        let (mut a, mut b) = (lo?, hi?);
        for _ in 0..100 {
            let m = 0.5 * (a + b);
            if mag(m) >= 1.0 {
                a = m;
            } else {
                b = m;
            }
        }
        let phase = self.loop_response(0.5 * (a + b), delay).arg().to_degrees();
        Some(180.0 + phase)
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
struct PidState {
    e_prev: f64,
    x_prev: f64,
    integral: f64,
}

/// The PID controller with its Tustin coefficients precomputed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pid {
    params: PidParams,
    kp: f64,
    lead_b0: f64,
    lead_b1: f64,
    lead_a1: f64,
    int_gain: f64,
    state: PidState,
}

impl Pid {
    /// Validates the parameters and designs the controller.
    pub fn new(params: PidParams) -> Result<Self, ParamError> {
        params.validate()?;
        let t = params.common.sample_period;
        let (_, wi, wd, wt) = params.corners();
        let c = 2.0 / t;
        let den = 1.0 + c / wt;
        Ok(Pid {
            params,
            kp: params.kp(),
            lead_b0: (1.0 + c / wd) / den,
            lead_b1: (1.0 - c / wd) / den,
            lead_a1: (1.0 - c / wt) / den,
            int_gain: wi * t / 2.0,
            state: PidState::default(),
        })
    }

    /// The parameters this controller was built with.
    pub fn params(&self) -> &PidParams {
        &self.params
    }

    /// The designed proportional gain Kp [A/m].
    pub fn kp(&self) -> f64 {
        self.kp
    }
}

impl Controller for Pid {
    fn step(&mut self, s: &Sample) -> Result<Command, StepError> {
        check_sample(s)?;
        let p = &self.params;
        let e = s.reference_position - s.position_measured;
        let st = self.state;
        let x = self.lead_b0 * e + self.lead_b1 * st.e_prev - self.lead_a1 * st.x_prev;
        let ff = if p.feedforward {
            (s.reference_acceleration - p.common.a_nominal * s.reference_velocity) / p.common.b_nominal
        } else {
            0.0
        };
        let mut integral = st.integral + self.int_gain * (x + st.x_prev);
        let mut raw = self.kp * (x + integral) + ff;
        if raw.abs() > p.common.current_limit && (integral - st.integral) * raw > 0.0 {
            integral = st.integral;
            raw = self.kp * (x + integral) + ff;
        }
        let cmd =
            Command { current: p.common.saturate(raw), tracking_error: -e, u_eq: ff, ..Command::default() };
        check_command(&cmd)?;
        self.state = PidState { e_prev: e, x_prev: x, integral };
        Ok(cmd)
    }

    fn reset(&mut self) {
        self.state = PidState::default();
    }

    fn check_restored(&self) -> Result<(), String> {
        let fresh = Pid::new(self.params).map_err(|e| format!("PID: {e}"))?;
        let design = |p: &Pid| [p.kp, p.lead_b0, p.lead_b1, p.lead_a1, p.int_gain].map(f64::to_bits);
        if design(&fresh) != design(self) {
            return Err("PID: its Tustin coefficients are not those its parameters give".into());
        }
        let s = &self.state;
        super::require_finite_state(
            "PID",
            &[("previous error", s.e_prev), ("lead state", s.x_prev), ("integral", s.integral)],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loop_gain_is_one_at_the_crossover() {
        let p = PidParams::default();
        let (wc, ..) = p.corners();
        let l = p.kp() * p.shape_magnitude(wc) * p.plant_magnitude(wc);
        assert!((l - 1.0).abs() < 1e-12, "|C P| at w_c = {l}");
        // Below the crossover the loop gain is larger, above it smaller.
        assert!(p.kp() * p.shape_magnitude(wc / 2.0) * p.plant_magnitude(wc / 2.0) > 1.0);
        assert!(p.kp() * p.shape_magnitude(wc * 2.0) * p.plant_magnitude(wc * 2.0) < 1.0);
    }

    #[test]
    fn phase_margin_of_the_design() {
        // Independent evaluation (numpy, same formula on a 2e6-point grid): 40.34 deg at
        // f_c = 30 Hz, 29.32 deg at 50 Hz, 23.79 deg at 60 Hz with 1.5 samples of delay.
        for (fc, pm) in [(30.0, 40.34), (50.0, 29.32), (60.0, 23.79)] {
            let p = PidParams { crossover_frequency: fc, ..Default::default() };
            let got = p.phase_margin(1.5).unwrap();
            assert!((got - pm).abs() < 0.02, "f_c = {fc}: {got} deg, expected {pm}");
        }
        // Dead time leaves |L| unchanged and lags by w_c delay T: PM(0) = PM(1.5) + 1.5 w_c T.
        let p = PidParams::default();
        let lag = 1.5 * 1e-3 * 2.0 * PI * 30.069_286 * 180.0 / PI;
        assert!((p.phase_margin(0.0).unwrap() - p.phase_margin(1.5).unwrap() - lag).abs() < 0.01);
    }

    #[test]
    fn kp_closed_form() {
        // Independent evaluation with complex arithmetic at w_c = 2 pi 30.
        let wc = 2.0 * PI * 30.0;
        let (wi, wd, wt) = (wc / 10.0, wc / 4.0, 4.0 * wc);
        let c_mag = (1.0f64 + (wi / wc).powi(2)).sqrt() * (1.0 + (wc / wd).powi(2)).sqrt()
            / (1.0 + (wc / wt).powi(2)).sqrt();
        let p_mag = 3.9124 / (wc * (wc * wc + 1.092f64 * 1.092).sqrt());
        let kp = 1.0 / (c_mag * p_mag);
        assert!((Pid::new(PidParams::default()).unwrap().kp() / kp - 1.0).abs() < 1e-12);
    }

    #[test]
    fn dc_step_of_the_discrete_lead_is_one_and_integrator_ramps() {
        // A constant error e: the lead's steady state is e (DC gain 1), and I grows by
        // w_i T e per sample once the lead has settled.
        let mut pid = Pid::new(PidParams {
            common: CommonParams { current_limit: 1e9, ..Default::default() },
            ..Default::default()
        })
        .unwrap();
        let s = Sample { reference_position: 1e-6, ..Default::default() };
        let mut last = Command::default();
        for _ in 0..2000 {
            last = pid.step(&s).unwrap();
        }
        let (_, wi, ..) = pid.params().corners();
        let x = pid.state.x_prev;
        assert!((x - 1e-6).abs() < 1e-15, "lead steady state {x}");
        let before = pid.state.integral;
        let next = pid.step(&s).unwrap();
        assert!(((pid.state.integral - before) - wi * 1e-3 * 1e-6).abs() < 1e-18);
        assert!(next.current > last.current);
        assert_eq!(next.tracking_error, -1e-6);
    }

    #[test]
    fn saturation_and_anti_windup() {
        let mut pid = Pid::new(PidParams::default()).unwrap();
        let s = Sample { reference_position: 1.0, ..Default::default() };
        for _ in 0..100 {
            let c = pid.step(&s).unwrap();
            assert_eq!(c.current, 3.0);
        }
        // The integrator froze while saturated: it holds what it had when saturation began.
        let frozen = pid.state.integral;
        pid.step(&s).unwrap();
        assert_eq!(pid.state.integral, frozen);
    }

    #[test]
    fn rejects_bad_parameters_and_inputs() {
        let mut p = PidParams::default();
        p.crossover_frequency = 600.0;
        let e = Pid::new(p).unwrap_err();
        assert_eq!(e.name, "pid_crossover_frequency");
        assert!(e.to_string().contains("Nyquist"));
        p.crossover_frequency = 0.0;
        assert_eq!(Pid::new(p).unwrap_err().name, "pid_crossover_frequency");
        let mut pid = Pid::new(PidParams::default()).unwrap();
        let before = pid.clone();
        let err = pid.step(&Sample { position_measured: f64::NAN, ..Default::default() }).unwrap_err();
        assert!(matches!(err, StepError::NonFiniteInput { name: "position_measured", .. }));
        assert_eq!(pid, before);
    }
}
