//! Fractional-order super-twisting algorithm, FOSTA (`docs/model.md` §4.6), without the
//! network.
//!
//! Every length is expressed in `length_unit` L (`docs/model.md` §4.3; default 1 mm),
//! because the paper's gains are only meaningful in millimetres: with `e_L = e / L`,
//! `e'_L = e' / L`, `v_L = v / L`, `r''_L = r'' / L` and `B_L = B_bar / L`,
//!
//! ```text
//! e = p_meas - r,   e' = (e_k - e_{k-1}) / T   (0 on the first sample),   v = r' + e'
//! g_k   = sig^a(e_L) = sgn(e_L) |e_L|^a
//! I_k   = D^(eta-1) g  (Grunwald-Letnikov integral of order 1 - eta, see `fractional`)
//! D_k   = D^eta g = (I_k - I_{k-1}) / T                     (I_{-1} = 0)
//! z_k   = e'_L + alpha1 I_k + alpha2 e_L                     [L/s]
//! u_eq  = (r''_L - alpha1 D_k - alpha2 e'_L - A_bar v_L) / B_L           [A]
//! u_st  = (-h1 Phi1(z_k) + omega_k) / B_L,   Phi1(z) = |z|^(1/2) sgn(z)  [A]
//! current = clamp(u_eq + u_st, -current_limit, current_limit)
//! omega_{k+1} = omega_k - T h2 Phi2(z_k),    Phi2(z) = sgn(z)/2,  omega_0 = 0
//! ```
//!
//! Order within sample k: the inputs give `e_k`, `z_k`; `u_k` uses `omega_k` (the value
//! before this sample's update, explicit Euler); then `omega` is advanced with `z_k`.
//! Defaults are the paper's: `eta = a = 1/2`, `alpha1 = 0.001`, `alpha2 = 175`, `h1 = 500`,
//! `h2 = 30`, `L = 1 mm`. The super-twisting integrator `omega` has no anti-windup: it moves by
//! at most `T h2 / 2` per sample (15 mm/s^2 per second, 4 mA/s in current with the defaults).
//!
//! [`Fosta`] is also the core of [`super::ann_fsa::AnnFsa`], which adds its network term to
//! the same `u_eq + u_st` through [`Fosta::evaluate`] and [`Fosta::commit`].

use super::fractional::{FractionalIntegral, GlDesign};
use super::{
    check_command, check_sample, require_half_open, require_non_negative, require_open, require_positive,
    sgn, sig_pow, Command, CommonParams, Controller, ErrorHistory, ParamError, Sample, StepError,
};
#[cfg(not(feature = "std"))]
use crate::math::Float;
use alloc::{format, string::String};
use serde::{Deserialize, Serialize};

/// FOSTA parameters. Gains act on quantities in `length_unit` (`docs/model.md` §4.3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FostaParams {
    /// Shared sample period, nominal model and current limit (SI).
    pub common: CommonParams,
    /// Length unit L \[m\] of e, e', z, the fractional term (default 0.001: millimetres), > 0.
    pub length_unit: f64,
    /// Fractional order `eta` in (0, 1) (default 0.5).
    pub eta: f64,
    /// Exponent `a` in (0, 1] of `sig^a(e)` (default 0.5). FMU name `sig_exponent`.
    pub sig_exponent: f64,
    /// `alpha1 >= 0`, gain of the fractional term of z (default 0.001).
    pub alpha1: f64,
    /// `alpha2 > 0` \[1/s\], gain of the proportional term of z (default 175).
    pub alpha2: f64,
    /// `h1 > 0` \[L^(1/2)/s^(3/2)\], super-twisting proportional gain (default 500).
    pub h1: f64,
    /// `h2 > 0` \[L/s^3\], super-twisting integral gain (default 30, the paper's experiment).
    pub h2: f64,
    /// Design of the compressed fractional operator (default [`GlDesign::default`]).
    pub fractional: GlDesign,
}

impl Default for FostaParams {
    fn default() -> Self {
        FostaParams {
            common: CommonParams::default(),
            length_unit: 1e-3,
            eta: 0.5,
            sig_exponent: 0.5,
            alpha1: 0.001,
            alpha2: 175.0,
            h1: 500.0,
            h2: 30.0,
            fractional: GlDesign::default(),
        }
    }
}

impl FostaParams {
    /// `docs/model.md` §4.9: the common checks; `length_unit > 0`, `eta` in (0, 1), `a` in
    /// (0, 1], `alpha1 >= 0`, `alpha2 > 0`, `h1 > 0`, `h2 > 0`, all finite; a valid fractional
    /// design.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.common.validate()?;
        require_positive("length_unit", self.length_unit)?;
        require_open("eta", self.eta, 0.0, 1.0)?;
        require_half_open("sig_exponent", self.sig_exponent, 0.0, 1.0)?;
        require_non_negative("alpha1", self.alpha1)?;
        require_positive("alpha2", self.alpha2)?;
        require_positive("h1", self.h1)?;
        require_positive("h2", self.h2)?;
        self.fractional.validate()
    }
}

/// Everything one FOSTA sample computes, before it is committed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FostaTerms {
    /// Tracking error e = p_meas - r \[m\].
    pub e: f64,
    /// Sliding variable z [length_unit/s].
    pub z: f64,
    /// Equivalent control \[A\].
    pub u_eq: f64,
    /// Super-twisting control \[A\].
    pub u_st: f64,
    /// `omega_k`, the super-twisting integrator used in `u_st` [length_unit/s^2].
    pub omega: f64,
    /// `B_bar / length_unit`, to convert accelerations in length_unit to currents.
    pub b_unit: f64,
    next_history: ErrorHistory,
    g: f64,
    /// `I_n` with `g` pushed (the operator's preview).
    integral: f64,
    next_omega: f64,
}

/// The FOSTA controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fosta {
    params: FostaParams,
    /// D^(eta-1) of sig^a(e_L).
    integral: FractionalIntegral,
    history: ErrorHistory,
    omega: f64,
}

/// Phi1(z) = |z|^(1/2) sgn(z).
pub fn phi1(z: f64) -> f64 {
    sgn(z) * z.abs().sqrt()
}

/// Phi2(z) = sgn(z)/2.
pub fn phi2(z: f64) -> f64 {
    0.5 * sgn(z)
}

impl Fosta {
    /// Validates the parameters and designs the fractional operator (order 1 - eta).
    pub fn new(params: FostaParams) -> Result<Self, ParamError> {
        params.validate()?;
        let integral = FractionalIntegral::with_design(
            1.0 - params.eta,
            params.common.sample_period,
            params.fractional,
        )?;
        Ok(Fosta { params, integral, history: ErrorHistory::default(), omega: 0.0 })
    }

    /// The parameters this controller was built with.
    pub fn params(&self) -> &FostaParams {
        &self.params
    }

    /// The super-twisting integrator `omega` that the next sample will use [length_unit/s^2].
    pub fn omega(&self) -> f64 {
        self.omega
    }

    /// The fractional operator (its last value is `D^(eta-1) sig^a(e_L)`).
    pub fn fractional(&self) -> &FractionalIntegral {
        &self.integral
    }

    /// Computes one sample from the inputs without changing the state.
    pub fn evaluate(&self, s: &Sample) -> Result<FostaTerms, StepError> {
        check_sample(s)?;
        let p = &self.params;
        let (t, l) = (p.common.sample_period, p.length_unit);
        let b_unit = p.common.b_nominal / l;
        let e = s.position_measured - s.reference_position;
        let mut next_history = self.history;
        let de = next_history.difference(e, t);
        let (e_l, de_l) = (e / l, de / l);
        let v_l = (s.reference_velocity + de) / l;
        let ddr_l = s.reference_acceleration / l;
        let g = sig_pow(e_l, p.sig_exponent);
        let i_now = self.integral.preview(g);
        let d_eta = (i_now - self.integral.value()) / t;
        let z = de_l + p.alpha1 * i_now + p.alpha2 * e_l;
        let u_eq = (ddr_l - p.alpha1 * d_eta - p.alpha2 * de_l - p.common.a_nominal * v_l) / b_unit;
        let u_st = (-p.h1 * phi1(z) + self.omega) / b_unit;
        Ok(FostaTerms {
            e,
            z,
            u_eq,
            u_st,
            omega: self.omega,
            b_unit,
            next_history,
            g,
            integral: i_now,
            next_omega: self.omega - t * p.h2 * phi2(z),
        })
    }

    /// Commits what [`Fosta::evaluate`] computed (it must come from this state).
    pub fn commit(&mut self, terms: &FostaTerms) {
        self.integral.push_previewed(terms.g, terms.integral);
        self.history = terms.next_history;
        self.omega = terms.next_omega;
    }

    /// The command of FOSTA for the terms of one sample, with `u_nn` added to the current.
    pub(crate) fn command(&self, terms: &FostaTerms, u_nn: f64, nn_estimate: f64) -> Command {
        Command {
            current: self.params.common.saturate(terms.u_eq + terms.u_st + u_nn),
            tracking_error: terms.e,
            sliding_variable: terms.z,
            u_eq: terms.u_eq,
            u_st: terms.u_st,
            u_nn,
            nn_estimate,
        }
    }
}

impl Controller for Fosta {
    fn step(&mut self, s: &Sample) -> Result<Command, StepError> {
        let terms = self.evaluate(s)?;
        // u_nn = -0.0 leaves u_eq + u_st unchanged bit for bit.
        let cmd = Command { u_nn: 0.0, ..self.command(&terms, -0.0, 0.0) };
        check_command(&cmd)?;
        self.commit(&terms);
        Ok(cmd)
    }

    fn reset(&mut self) {
        self.integral.reset();
        self.history = ErrorHistory::default();
        self.omega = 0.0;
    }

    fn check_restored(&self) -> Result<(), String> {
        let fresh = Fosta::new(self.params).map_err(|e| format!("FOSTA: {e}"))?;
        if !self.integral.same_design(&fresh.integral) {
            return Err("FOSTA: its fractional operator is not the one its parameters give".into());
        }
        if !self.integral.state_is_finite() {
            return Err("FOSTA: a state of its fractional operator is not finite".into());
        }
        self.history.check("FOSTA")?;
        super::require_finite_state("FOSTA", &[("omega", self.omega)])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::fractional::FullGl;
    use crate::control::test_support::{run_loop, scan_sample, PlantCase};

    #[test]
    fn control_law_by_hand_over_two_samples() {
        let p = FostaParams::default();
        let mut c = Fosta::new(p).unwrap();
        let (t, l, a_bar, b_bar): (f64, f64, f64, f64) = (1e-3, 1e-3, -1.092, 3.9124);
        let bl = b_bar / l;
        // Sample 0: e = 2 um = 2e-3 mm, r'' = 0.1 m/s^2, no history: e' = 0, v = r' = 0.01.
        let s0 = Sample {
            position_measured: 2e-6,
            reference_velocity: 0.01,
            reference_acceleration: 0.1,
            ..Default::default()
        };
        let c0 = c.step(&s0).unwrap();
        let e0 = 2e-6 / l;
        let g0 = e0.sqrt();
        let i0 = t.sqrt() * g0; // T^beta w_0 g_0, beta = 1/2
        let z0 = 0.001 * i0 + 175.0 * e0;
        let u_eq0 = (0.1 / l - 0.001 * (i0 / t) - a_bar * (0.01 / l)) / bl;
        let u_st0 = (-500.0 * z0.sqrt()) / bl;
        assert!((c0.sliding_variable - z0).abs() < 1e-15 * z0.abs());
        assert!((c0.u_eq - u_eq0).abs() < 1e-14 * u_eq0.abs());
        assert!((c0.u_st - u_st0).abs() < 1e-14 * u_st0.abs());
        assert_eq!(c0.current, p.common.saturate(c0.u_eq + c0.u_st));
        assert_eq!(c0.tracking_error, 2e-6);
        assert_eq!(c.omega(), -t * 30.0 * 0.5, "omega_1 = -T h2 sgn(z0)/2");
        // Sample 1: e = -1 um, e' = -3e-3 m/s; I_1 = T^beta (g_1 + beta g_0).
        let s1 = Sample { position_measured: -1e-6, reference_velocity: 0.01, ..Default::default() };
        let c1 = c.step(&s1).unwrap();
        let e1 = -1e-6 / l;
        let de1 = (-1e-6 - 2e-6) / t / l;
        let g1 = -(e1.abs().sqrt());
        let i1 = t.sqrt() * (g1 + 0.5 * g0);
        let z1 = de1 + 0.001 * i1 + 175.0 * e1;
        let v1 = 0.01 / l + de1;
        let u_eq1 = (0.0 - 0.001 * (i1 - i0) / t - 175.0 * de1 - a_bar * v1) / bl;
        let u_st1 = (-500.0 * -(z1.abs().sqrt()) + (-t * 15.0)) / bl;
        assert!((c1.sliding_variable - z1).abs() < 1e-14 * z1.abs());
        assert!((c1.u_eq - u_eq1).abs() < 1e-13 * u_eq1.abs());
        assert!((c1.u_st - u_st1).abs() < 1e-13 * u_st1.abs());
        assert_eq!(c.omega(), -t * 15.0 + t * 15.0, "z1 < 0 brings omega back");
    }

    #[test]
    fn length_unit_only_rescales_the_linear_part() {
        // With alpha1 = 0 and a = 1 every term is linear in the length, except h1 Phi1(z):
        // with h1 scaled by sqrt(L'/L) and h2 by L'/L the current is the same in any unit.
        let base = FostaParams { alpha1: 0.0, ..FostaParams::default() };
        let si = FostaParams { length_unit: 1.0, h1: 500.0 * 1e-3f64.sqrt(), h2: 30.0 * 1e-3, ..base };
        let (mut mm, mut m) = (Fosta::new(base).unwrap(), Fosta::new(si).unwrap());
        for k in 0..3000 {
            let s = scan_sample(k, 3e-6 * (k as f64 * 0.013).sin());
            let (a, b) = (mm.step(&s).unwrap(), m.step(&s).unwrap());
            assert!((a.current - b.current).abs() < 1e-9 * (1.0 + a.current.abs()), "sample {k}");
            assert!((a.sliding_variable * 1e-3 - b.sliding_variable).abs() < 1e-12);
        }
    }

    #[test]
    fn fractional_terms_agree_with_full_gl() {
        // z uses D^(eta-1) g; u_eq uses the backward difference of the same integral.
        let mut c = Fosta::new(FostaParams { alpha2: 1.0, h1: 1.0, ..FostaParams::default() }).unwrap();
        let mut full = FullGl::new(0.5, 1e-3).unwrap();
        for k in 0..2000 {
            let err = 4e-6 * (k as f64 * 0.01).sin();
            let s = scan_sample(k, err);
            let t = c.evaluate(&s).unwrap();
            let g = sig_pow(err / 1e-3, 0.5);
            let i = full.push(g);
            let e_l = t.e / 1e-3;
            let de_l = if k == 0 { 0.0 } else { (t.e - c.history.previous().unwrap()) / 1e-3 / 1e-3 };
            let z = de_l + 0.001 * i + e_l;
            assert!((t.z - z).abs() < 1e-9 * (1.0 + z.abs()), "sample {k}: {} vs {z}", t.z);
            c.commit(&t);
        }
    }

    #[test]
    fn tracks_the_scan_on_the_nominal_and_the_perturbed_plant() {
        // Measured: nominal 1.121 um RMS / 1.79 um peak, perturbed 1.494 um / 2.68 um. With
        // h1 = 500 and the one-sample delay the super-twisting loop settles into a limit
        // cycle of about 9 samples (|z| ~ 1.2 mm/s, |e| ~ 1.8 um), even on the nominal plant:
        // this is the "~1 um" of `docs/model.md` §4.3 (h1 = 50 gives 0.011 um).
        let mut c = Fosta::new(FostaParams::default()).unwrap();
        let nominal = run_loop(&mut c, PlantCase::Nominal);
        c.reset();
        let perturbed = run_loop(&mut c, PlantCase::Perturbed);
        println!(
            "FOSTA: nominal {:.3e} / {:.3e}, perturbed {:.3e} / {:.3e}",
            nominal.rms, nominal.peak, perturbed.rms, perturbed.peak
        );
        assert!(nominal.rms < 1.6e-6 && nominal.peak < 2.7e-6, "nominal {} {}", nominal.rms, nominal.peak);
        assert!(
            perturbed.rms < 2.2e-6 && perturbed.peak < 4e-6,
            "perturbed {} {}",
            perturbed.rms,
            perturbed.peak
        );
        let mut quiet = Fosta::new(FostaParams { h1: 50.0, ..FostaParams::default() }).unwrap();
        let small = run_loop(&mut quiet, PlantCase::Nominal);
        assert!(small.rms < 2e-8, "h1 = 50: {}", small.rms);
    }

    #[test]
    fn nan_input_is_an_error_and_changes_nothing() {
        let mut c = Fosta::new(FostaParams::default()).unwrap();
        for k in 0..50 {
            c.step(&scan_sample(k, 1e-6)).unwrap();
        }
        let before = c.clone();
        for name in
            ["position_measured", "reference_position", "reference_velocity", "reference_acceleration"]
        {
            let mut s = scan_sample(50, 1e-6);
            match name {
                "position_measured" => s.position_measured = f64::NAN,
                "reference_position" => s.reference_position = f64::NEG_INFINITY,
                "reference_velocity" => s.reference_velocity = f64::NAN,
                _ => s.reference_acceleration = f64::INFINITY,
            }
            let err = c.step(&s).unwrap_err();
            assert!(
                matches!(err, StepError::NonFiniteInput { name: n, value } if n == name && !value.is_finite()),
                "{err}"
            );
            assert_eq!(c, before);
        }
        // A finite input that makes the law overflow is a NonFiniteOutput, also without effect.
        let huge = Sample { position_measured: 1e306, ..Default::default() };
        assert!(matches!(c.step(&huge), Err(StepError::NonFiniteOutput { .. })));
        assert_eq!(c, before);
    }

    #[test]
    fn reset_returns_to_the_initial_state() {
        let fresh = Fosta::new(FostaParams::default()).unwrap();
        let mut c = fresh.clone();
        for k in 0..100 {
            c.step(&scan_sample(k, 1e-6)).unwrap();
        }
        assert_ne!(c, fresh);
        c.reset();
        assert_eq!(c, fresh);
    }

    #[test]
    fn rejects_every_invalid_parameter() {
        let d = FostaParams::default();
        let c = d.common;
        let cases = [
            (FostaParams { eta: 0.0, ..d }, "eta"),
            (FostaParams { eta: 1.0, ..d }, "eta"),
            (FostaParams { eta: f64::NAN, ..d }, "eta"),
            (FostaParams { sig_exponent: 0.0, ..d }, "sig_exponent"),
            (FostaParams { sig_exponent: 1.0 + 1e-12, ..d }, "sig_exponent"),
            (FostaParams { alpha1: -1e-9, ..d }, "alpha1"),
            (FostaParams { alpha2: 0.0, ..d }, "alpha2"),
            (FostaParams { h1: 0.0, ..d }, "h1"),
            (FostaParams { h1: -5.0, ..d }, "h1"),
            (FostaParams { h2: 0.0, ..d }, "h2"),
            (FostaParams { length_unit: 0.0, ..d }, "length_unit"),
            (FostaParams { length_unit: -1e-3, ..d }, "length_unit"),
            (FostaParams { length_unit: f64::INFINITY, ..d }, "length_unit"),
            (FostaParams { common: CommonParams { sample_period: -1e-3, ..c }, ..d }, "sample_period"),
            (FostaParams { common: CommonParams { b_nominal: 0.0, ..c }, ..d }, "B_nominal"),
            (FostaParams { common: CommonParams { a_nominal: f64::INFINITY, ..c }, ..d }, "A_nominal"),
            (FostaParams { common: CommonParams { current_limit: -3.0, ..c }, ..d }, "current_limit"),
            (FostaParams { fractional: GlDesign { head: 0, ..d.fractional }, ..d }, "fractional_head"),
        ];
        for (p, name) in cases {
            let err = Fosta::new(p).unwrap_err();
            assert_eq!(err.name, name, "{err}");
        }
        assert!(Fosta::new(FostaParams { sig_exponent: 1.0, alpha1: 0.0, ..d }).is_ok());
    }

    #[test]
    fn serde_round_trip_continues_identically_with_a_fixed_size() {
        let mut c = Fosta::new(FostaParams::default()).unwrap();
        for k in 0..10 {
            c.step(&scan_sample(k, 1e-7 * k as f64)).unwrap();
        }
        let early = postcard::to_allocvec(&c).unwrap();
        for k in 10..10_000 {
            c.step(&scan_sample(k, 1e-6 * (k as f64 * 0.01).sin())).unwrap();
        }
        let late = postcard::to_allocvec(&c).unwrap();
        assert_eq!(early.len(), late.len());
        let mut back: Fosta = postcard::from_bytes(&late).unwrap();
        assert_eq!(back, c);
        for k in 10_000..10_200 {
            let s = scan_sample(k, 2e-6 * (k as f64 * 0.02).cos());
            assert_eq!(back.step(&s).unwrap(), c.step(&s).unwrap());
        }
    }
}
