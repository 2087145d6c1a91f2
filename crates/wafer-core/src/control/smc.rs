//! Conventional sliding-mode control with a boundary layer (`docs/model.md` §4.5), SI gains.
//!
//! ```text
//! e = p_meas - r,   e' = (e_k - e_{k-1}) / T,   v = r' + e'
//! s = e' + lambda e
//! u = (r'' - lambda e' - A_bar v) / B_bar  -  (K / B_bar) sat(s / phi)
//!     \______________ u_eq ____________/     \_______ u_st _______/
//! sat(x) = clamp(x, -1, 1);  phi = 0 gives sgn(s) (with sgn(0) = 0): the chattering law
//! current = clamp(u, -current_limit, current_limit)
//! ```
//!
//! Defaults: `lambda = 175 1/s`, `K = 1 m/s^2`, `phi = 1/300 m/s`. Unlike FOSTA and ANN-FSA
//! the gains are in SI units (no `length_unit`). The only state is the previous error.

use super::{
    check_command, check_sample, require_non_negative, require_positive, sgn, Command, CommonParams,
    Controller, ErrorHistory, ParamError, Sample, StepError,
};
use alloc::{format, string::String};
use serde::{Deserialize, Serialize};

/// SMC parameters (SI).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SmcParams {
    /// Shared sample period, nominal model and current limit.
    pub common: CommonParams,
    /// `lambda` of `s = e' + lambda e` \[1/s\] (default 175), > 0. FMU name `smc_lambda`.
    pub lambda: f64,
    /// Switching gain `K` \[m/s^2\] (default 1), >= 0. FMU name `smc_gain`.
    pub gain: f64,
    /// Boundary-layer width `phi` \[m/s\] (default 1/300), >= 0; 0 gives the sign function.
    /// FMU name `smc_boundary_layer`.
    pub boundary_layer: f64,
}

impl Default for SmcParams {
    fn default() -> Self {
        SmcParams { common: CommonParams::default(), lambda: 175.0, gain: 1.0, boundary_layer: 1.0 / 300.0 }
    }
}

impl SmcParams {
    /// `docs/model.md` §4.9: the common checks, `lambda > 0`, `phi >= 0`, and `K >= 0` (all
    /// finite).
    pub fn validate(&self) -> Result<(), ParamError> {
        self.common.validate()?;
        require_positive("smc_lambda", self.lambda)?;
        require_non_negative("smc_gain", self.gain)?;
        require_non_negative("smc_boundary_layer", self.boundary_layer)
    }
}

/// The SMC controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Smc {
    params: SmcParams,
    history: ErrorHistory,
}

impl Smc {
    /// Validates the parameters.
    pub fn new(params: SmcParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(Smc { params, history: ErrorHistory::default() })
    }

    /// The parameters this controller was built with.
    pub fn params(&self) -> &SmcParams {
        &self.params
    }

    /// `sat(s/phi)`, or `sgn(s)` when `phi = 0`.
    fn switching(&self, s: f64) -> f64 {
        let phi = self.params.boundary_layer;
        if phi > 0.0 {
            (s / phi).clamp(-1.0, 1.0)
        } else {
            sgn(s)
        }
    }
}

impl Controller for Smc {
    fn step(&mut self, s: &Sample) -> Result<Command, StepError> {
        check_sample(s)?;
        let p = &self.params;
        let (t, a, b) = (p.common.sample_period, p.common.a_nominal, p.common.b_nominal);
        let e = s.position_measured - s.reference_position;
        let mut history = self.history;
        let de = history.difference(e, t);
        let v = s.reference_velocity + de;
        let sliding = de + p.lambda * e;
        let u_eq = (s.reference_acceleration - p.lambda * de - a * v) / b;
        let u_st = -(p.gain / b) * self.switching(sliding);
        let cmd = Command {
            current: p.common.saturate(u_eq + u_st),
            tracking_error: e,
            sliding_variable: sliding,
            u_eq,
            u_st,
            ..Command::default()
        };
        check_command(&cmd)?;
        self.history = history;
        Ok(cmd)
    }

    fn reset(&mut self) {
        self.history = ErrorHistory::default();
    }

    fn check_restored(&self) -> Result<(), String> {
        Smc::new(self.params).map_err(|e| format!("SMC: {e}"))?;
        self.history.check("SMC")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::test_support::{run_loop, scan_sample, PlantCase};

    #[test]
    fn control_law_by_hand() {
        let mut smc = Smc::new(SmcParams::default()).unwrap();
        let (a, b, lambda, k, phi) = (-1.092, 3.9124, 175.0, 1.0, 1.0 / 300.0);
        let s0 = Sample { position_measured: 1e-5, reference_acceleration: 0.2, ..Default::default() };
        let c0 = smc.step(&s0).unwrap();
        // First sample: e' = 0, v = r' = 0, s = lambda e = 1.75e-3 (inside the boundary layer).
        let sl = lambda * 1e-5;
        assert_eq!(c0.sliding_variable, sl);
        assert!((c0.u_eq - 0.2 / b).abs() < 1e-15);
        assert!((c0.u_st + k / b * sl / phi).abs() < 1e-15);
        assert_eq!(c0.current, c0.u_eq + c0.u_st);
        assert_eq!(c0.tracking_error, 1e-5);
        // Second sample: e' = (3e-5 - 1e-5)/T = 0.02 m/s, v = r' + e'.
        let s1 = Sample { position_measured: 3e-5, reference_velocity: 0.01, ..Default::default() };
        let c1 = smc.step(&s1).unwrap();
        let de = (3e-5 - 1e-5) / 1e-3;
        let sl = de + lambda * 3e-5;
        assert!((c1.sliding_variable - sl).abs() < 1e-15);
        let u_eq = (0.0 - lambda * de - a * (0.01 + de)) / b;
        assert!((c1.u_eq - u_eq).abs() < 1e-13);
        assert_eq!(c1.u_st, -k / b, "outside the boundary layer the switching term is -K/B");
        assert_eq!(c1.current, c1.u_eq + c1.u_st);
        // A large error saturates the current.
        let c2 = smc.step(&Sample { position_measured: 1e-2, ..Default::default() }).unwrap();
        assert_eq!(c2.current, -3.0);
        assert!(c2.u_eq + c2.u_st < -3.0);
    }

    #[test]
    fn zero_boundary_layer_is_the_sign_function() {
        let p = SmcParams { boundary_layer: 0.0, ..Default::default() };
        let mut smc = Smc::new(p).unwrap();
        let c = smc.step(&Sample { position_measured: 1e-12, ..Default::default() }).unwrap();
        assert_eq!(c.u_st, -1.0 / 3.9124);
        smc.reset();
        let c = smc.step(&Sample { position_measured: -1e-12, ..Default::default() }).unwrap();
        assert_eq!(c.u_st, 1.0 / 3.9124);
        smc.reset();
        let c = smc.step(&Sample::default()).unwrap();
        assert_eq!(c.u_st, 0.0, "sgn(0) = 0");
    }

    #[test]
    fn tracks_the_scan_on_the_nominal_and_the_perturbed_plant() {
        // Measured: nominal 2.33 nm RMS / 5.2 nm peak (inside the boundary layer the law is
        // linear and the model exact), perturbed 2.27 um / 3.20 um.
        let mut smc = Smc::new(SmcParams::default()).unwrap();
        let nominal = run_loop(&mut smc, PlantCase::Nominal);
        smc.reset();
        let perturbed = run_loop(&mut smc, PlantCase::Perturbed);
        println!(
            "SMC: nominal {:.3e} / {:.3e}, perturbed {:.3e} / {:.3e}",
            nominal.rms, nominal.peak, perturbed.rms, perturbed.peak
        );
        assert!(nominal.rms < 4e-9 && nominal.peak < 1e-8, "nominal {} {}", nominal.rms, nominal.peak);
        assert!(
            perturbed.rms < 3.5e-6 && perturbed.peak < 5e-6,
            "perturbed {} {}",
            perturbed.rms,
            perturbed.peak
        );
    }

    #[test]
    fn nan_input_is_an_error_and_changes_nothing() {
        let mut smc = Smc::new(SmcParams::default()).unwrap();
        smc.step(&scan_sample(400, 1e-6)).unwrap();
        let before = smc.clone();
        for bad in [f64::NAN, f64::INFINITY] {
            let mut s = scan_sample(401, 1e-6);
            s.reference_velocity = bad;
            let err = smc.step(&s).unwrap_err();
            assert!(matches!(err, StepError::NonFiniteInput { name: "reference_velocity", .. }));
            assert_eq!(smc, before);
        }
    }

    #[test]
    fn reset_returns_to_the_initial_state() {
        let fresh = Smc::new(SmcParams::default()).unwrap();
        let mut smc = fresh.clone();
        for k in 0..100 {
            smc.step(&scan_sample(k, 1e-6)).unwrap();
        }
        assert_ne!(smc, fresh);
        smc.reset();
        assert_eq!(smc, fresh);
    }

    #[test]
    fn rejects_every_invalid_parameter() {
        let d = SmcParams::default();
        let c = d.common;
        let cases = [
            (SmcParams { lambda: 0.0, ..d }, "smc_lambda"),
            (SmcParams { lambda: -1.0, ..d }, "smc_lambda"),
            (SmcParams { lambda: f64::NAN, ..d }, "smc_lambda"),
            (SmcParams { boundary_layer: -1e-3, ..d }, "smc_boundary_layer"),
            (SmcParams { boundary_layer: f64::INFINITY, ..d }, "smc_boundary_layer"),
            (SmcParams { gain: -1.0, ..d }, "smc_gain"),
            (SmcParams { common: CommonParams { sample_period: 0.0, ..c }, ..d }, "sample_period"),
            (SmcParams { common: CommonParams { sample_period: f64::NAN, ..c }, ..d }, "sample_period"),
            (SmcParams { common: CommonParams { b_nominal: 0.0, ..c }, ..d }, "B_nominal"),
            (SmcParams { common: CommonParams { b_nominal: f64::INFINITY, ..c }, ..d }, "B_nominal"),
            (SmcParams { common: CommonParams { a_nominal: f64::NAN, ..c }, ..d }, "A_nominal"),
            (SmcParams { common: CommonParams { current_limit: 0.0, ..c }, ..d }, "current_limit"),
        ];
        for (p, name) in cases {
            let err = Smc::new(p).unwrap_err();
            assert_eq!(err.name, name, "{err}");
            assert!(err.to_string().contains("expected"));
        }
        assert!(Smc::new(SmcParams { boundary_layer: 0.0, gain: 0.0, ..d }).is_ok());
    }

    #[test]
    fn serde_round_trip_continues_identically_with_a_fixed_size() {
        let mut smc = Smc::new(SmcParams::default()).unwrap();
        for k in 0..10 {
            smc.step(&scan_sample(k, 1e-6 * k as f64)).unwrap();
        }
        let early = postcard::to_allocvec(&smc).unwrap();
        for k in 10..10_000 {
            smc.step(&scan_sample(k, 1e-6 * (k as f64 * 0.01).sin())).unwrap();
        }
        let late = postcard::to_allocvec(&smc).unwrap();
        assert_eq!(early.len(), late.len());
        let mut back: Smc = postcard::from_bytes(&late).unwrap();
        assert_eq!(back, smc);
        for k in 10_000..10_100 {
            let s = scan_sample(k, 2e-6);
            assert_eq!(back.step(&s).unwrap(), smc.step(&s).unwrap());
        }
    }
}
