//! ANN-FSA: adaptive RBF neural network plus fractional-order super-twisting (`docs/model.md`
//! §4.7), the paper's controller.
//!
//! # Control law
//!
//! ANN-FSA is [`Fosta`] (see `fosta.rs` for `e`, `z`, `u_eq`, `u_st`, `omega`, all in
//! `length_unit` L) plus a network term:
//!
//! ```text
//! u      = u_eq + u_st + u_nn,   current = clamp(u, -current_limit, current_limit)
//! u_nn   = -f_hat / B_L,         f_hat = W^T h(x)                       [L/s^2]
//! x      = [s_z z_k,  s_dz z'_k]            (s_z = nn_input_scale_z, s_dz = nn_input_scale_dz)
//! z'_k   = (z_k - z_{k-1}) / T  (0 on the first sample), optionally low-pass filtered:
//!          zf_k = zf_{k-1} + (1 - e^(-2 pi f_c T)) (z'_k - zf_{k-1})     (f_c = dz_filter_cutoff)
//! h_j(x) = exp(-||x - c_j||^2 / (2 b^2)),  j = 1..5,  c_j = (c_1j, c_2j),
//!          c_1 = [-3 -1 0 1 3],  c_2 = [-7 -3 0 3 7],  b = nn_width = 50
//! ```
//!
//! Adaptive law (corrected, `docs/model.md` §4.8 item 1) and its discretisation, explicit
//! Euler:
//!
//! ```text
//! W'        = gamma h(x) [ (1 + rho) Phi2(z) - Phi1'(z) omega ] - sigma W
//! Phi1'(z)  = min( 1/(2 sqrt|z|),  kappa / (T gamma ||h(x)||^2) )
//! W_{k+1}   = W_k + T ( gamma h(x_k) [ (1 + rho) Phi2(z_k) - Phi1'(z_k) omega_k ] - sigma W_k )
//! then, if w_max > 0 and ||W_{k+1}|| > w_max:  W_{k+1} <- w_max W_{k+1} / ||W_{k+1}||
//! ```
//!
//! with `W_0 = 0`, `sigma = leakage`. Order within sample k: FOSTA's terms give `z_k`,
//! `u_eq`, `u_st` (with `omega_k`); then `x_k`, `h(x_k)` and `u_nn = -W_k^T h(x_k) / B_L`,
//! with the weights **before** this sample's update; `u_k` is output; then `W` and `omega`
//! advance with `z_k` and `omega_k` (both explicit Euler, so the network sees the same
//! `omega_k` that `u_st` used). With `gamma = 0` the weights stay 0, `u_nn = -0` and the
//! current is FOSTA's bit for bit.
//!
//! The cap bounds the discrete gain of the `omega` term: one update changes `f_hat` (at the
//! same x) by `T gamma ||h||^2 Phi1' omega <= kappa |omega|`, so the network cannot move by
//! more than `kappa` times the super-twisting integrator per sample, and `Phi1'` stays
//! finite at `z = 0` (`kappa` in (0, 1], default 0.5).
//!
//! # Deviations from the paper (`docs/model.md` §4.8) and choices
//!
//! 1. Eq. 21 adds the scalar `Phi1'(z) omega` to the vector `(1 + rho) Phi2 h`; the Lyapunov
//!    proof's cross term `2 rho W~^T h [(1 + rho) Phi2 - Phi1' omega]` is cancelled only when
//!    `h` multiplies both terms, which is the law used here.
//! 2. `v` in `u_eq` is undefined in the paper: `v = r' + (e_k - e_{k-1}) / T`.
//! 3. `omega = -h2 int Phi2` lacks its `dt`: `omega = -h2 int Phi2 dt`.
//! 4. Theorem 1 requires `h2 = rho^2 + rho (1 + h1)` (100.24), the experiment uses 30: the
//!    default ([`AnnFsaParams::paper`]) keeps 30, [`AnnFsaParams::theorem`] uses the formula,
//!    and [`AnnFsaParams::theorem_warning`] gives the message to log (not an error).
//! 5. The determinant's roots are `-(1 + rho) +- sqrt(2 h1 - rho^2)`, the paper writes
//!    `sqrt(2 h1 - rho)`; [`AnnFsaParams::theorem_region_gain`] uses the paper's form, which
//!    is the stricter (safe) one for `rho < 1`.
//! 6. The region bound has `+rho` in the statement and `-rho` in the proof: `-rho` is used.
//! 7. Gains are meaningful only in millimetres: `length_unit` (`docs/model.md` §4.3).
//! 8. With `b = 50` every basis value is within [0.988, 1] wherever `|z|`, `|z'|` are a few
//!    units, so the five weights act together as **one adaptive bias** (extra integral
//!    action on `z`), not as a function approximator. The paper's values are kept as the
//!    default; `nn_input_scale_z`, `nn_input_scale_dz` (and `nn_width`) let users spread the
//!    inputs over the centres. Conversely, the backward-difference `z'` (in L/s^2) swings by
//!    hundreds during the super-twisting limit cycle of the paper's gains, where every `h_j`
//!    is ~0: the network then adapts only near the cycle's turning points. In the tests'
//!    perturbed loop, `nn_input_scale_dz = 0.01` (or `dz_filter_cutoff = 10`) lowers the
//!    RMS error from 1.49 um to 1.21 um (1.25 um), against 1.49 um for FOSTA.
//!
//! Not in the paper, all with defaults that reproduce it: the `kappa` cap of `Phi1'`; the
//! backward-difference `z'` and its optional low-pass filter (`dz_filter_cutoff = 0`: off);
//! the projection `||W|| <= w_max` (`w_max = 0`: off) and sigma-leakage (`leakage = 0`: off).

use super::fosta::{phi2, Fosta, FostaParams};
use super::{
    check_command, require_half_open, require_non_negative, require_positive, Command, Controller,
    ErrorHistory, ParamError, Sample, StepError,
};
#[cfg(not(feature = "std"))]
use crate::math::Float;
use crate::shown::Shown;
use alloc::{format, string::String, vec, vec::Vec};
use core::f64::consts::PI;
use nalgebra::SVector;
use serde::{Deserialize, Serialize};

/// Number of Gaussian basis functions J.
pub const NN_SIZE: usize = 5;

/// The weight and basis vectors.
pub type NnVector = SVector<f64, NN_SIZE>;

/// Centres `c_j = (c_1j, c_2j)` of the basis functions (the paper's), in the units of the
/// scaled input x: `c_1 = [-3 -1 0 1 3]` for z, `c_2 = [-7 -3 0 3 7]` for z'.
pub const NN_CENTRES: [[f64; 2]; NN_SIZE] = [[-3.0, -7.0], [-1.0, -3.0], [0.0, 0.0], [1.0, 3.0], [3.0, 7.0]];

/// `h(x)`: `h_j = exp(-||x - c_j||^2 / (2 width^2))`.
pub fn gaussian_basis(x: [f64; 2], width: f64) -> NnVector {
    let k = 0.5 / (width * width);
    NnVector::from_fn(|j, _| {
        let (d1, d2) = (x[0] - NN_CENTRES[j][0], x[1] - NN_CENTRES[j][1]);
        (-(d1 * d1 + d2 * d2) * k).exp()
    })
}

/// Theorem 1's `h2 = rho^2 + rho (1 + h1)`.
pub fn theorem_h2(rho: f64, h1: f64) -> f64 {
    rho * rho + rho * (1.0 + h1)
}

/// Theorem 1's lower bound on h1: `max(rho^2 + rho + 1/2, (rho^2 + 3 rho + 1)/2)`.
pub fn theorem_h1_min(rho: f64) -> f64 {
    (rho * rho + rho + 0.5).max((rho * rho + 3.0 * rho + 1.0) / 2.0)
}

/// ANN-FSA parameters: FOSTA's (the super-twisting part, same names and meaning) and the
/// network's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AnnFsaParams {
    /// The FOSTA core: sample period, nominal model, current limit, length unit, eta, a,
    /// alpha1, alpha2, h1, h2 (default 30, the paper's experiment; Theorem 1 wants
    /// [`theorem_h2`]) and the fractional operator's design.
    pub fosta: FostaParams,
    /// `rho > 0` of the adaptive law and Theorem 1 (default 0.2).
    pub rho: f64,
    /// Adaptation gain `gamma >= 0` (default 1; 0 freezes W = 0 and gives FOSTA).
    pub gamma: f64,
    /// Width `b_j = b > 0` of every basis function (default 50).
    pub nn_width: f64,
    /// Cap `kappa` in (0, 1] of the discrete gain of the `omega` term (default 0.5).
    pub kappa: f64,
    /// Scale `s_z > 0` of z in the network input (default 1).
    pub nn_input_scale_z: f64,
    /// Scale `s_dz > 0` of z' in the network input (default 1).
    pub nn_input_scale_dz: f64,
    /// Cut-off \[Hz\] of the first-order low-pass filter on z', >= 0 (default 0: no filter).
    pub dz_filter_cutoff: f64,
    /// Projection radius `||W|| <= w_max`, >= 0 (default 0: no projection).
    pub w_max: f64,
    /// Sigma-leakage \[1/s\], `0 <= leakage < 1/T` (default 0: none).
    pub leakage: f64,
}

impl Default for AnnFsaParams {
    fn default() -> Self {
        Self::with_fosta(FostaParams::default())
    }
}

impl AnnFsaParams {
    /// The paper's values (the default): h2 = 30, outside Theorem 1.
    pub fn paper() -> Self {
        Self::default()
    }

    /// The paper's values with `h2 = rho^2 + rho (1 + h1)` (100.24) as Theorem 1 requires.
    pub fn theorem() -> Self {
        let p = Self::default();
        AnnFsaParams { fosta: FostaParams { h2: theorem_h2(p.rho, p.fosta.h1), ..p.fosta }, ..p }
    }

    /// FOSTA's parameters `f` with the paper's network.
    pub fn with_fosta(f: FostaParams) -> Self {
        AnnFsaParams {
            fosta: f,
            rho: 0.2,
            gamma: 1.0,
            nn_width: 50.0,
            kappa: 0.5,
            nn_input_scale_z: 1.0,
            nn_input_scale_dz: 1.0,
            dz_filter_cutoff: 0.0,
            w_max: 0.0,
            leakage: 0.0,
        }
    }

    /// The FOSTA part of these parameters.
    pub fn fosta(&self) -> FostaParams {
        self.fosta
    }

    /// Theorem 1's `h2 = rho^2 + rho (1 + h1)` for these `rho`, `h1`.
    pub fn theorem_h2(&self) -> f64 {
        theorem_h2(self.rho, self.fosta.h1)
    }

    /// Whether `h2` equals Theorem 1's value (to 1e-9 relative).
    pub fn h2_satisfies_theorem(&self) -> bool {
        let want = self.theorem_h2();
        (self.fosta.h2 - want).abs() <= 1e-9 * want.abs().max(1.0)
    }

    /// Whether `h1` satisfies Theorem 1's lower bound [`theorem_h1_min`].
    pub fn h1_satisfies_theorem(&self) -> bool {
        self.fosta.h1 >= theorem_h1_min(self.rho)
    }

    /// Theorem 1's region `|Phi1(z)| <= |eps| / G` with
    /// `G = min(sqrt(2 h1 - rho) - 1 - rho, -rho + (2 h1 - 1)/(2 (rho + 1)))`
    /// (`docs/model.md` §4.8 items 5, 6); `None` when `G <= 0` (no certified region). 30.42
    /// with the paper's values.
    pub fn theorem_region_gain(&self) -> Option<f64> {
        let (h1, rho) = (self.fosta.h1, self.rho);
        let g = ((2.0 * h1 - rho).sqrt() - 1.0 - rho).min(-rho + (2.0 * h1 - 1.0) / (2.0 * (rho + 1.0)));
        (g > 0.0).then_some(g)
    }

    /// The warning to log when the gains are outside Theorem 1 (`docs/model.md` §4.8 item 4),
    /// else `None`.
    pub fn theorem_warning(&self) -> Option<String> {
        let mut parts = Vec::new();
        if !self.h2_satisfies_theorem() {
            parts.push(format!(
                "h2 = {} differs from Theorem 1's h2 = rho^2 + rho (1 + h1) = {}",
                Shown(self.fosta.h2),
                Shown(self.theorem_h2())
            ));
        }
        if !self.h1_satisfies_theorem() {
            parts.push(format!(
                "h1 = {} is below Theorem 1's bound {}",
                Shown(self.fosta.h1),
                Shown(theorem_h1_min(self.rho))
            ));
        }
        (!parts.is_empty())
            .then(|| format!("{}: the stability proof does not cover these gains", parts.join("; ")))
    }

    /// `docs/model.md` §4.9: FOSTA's checks; `rho > 0`, `gamma >= 0`, `nn_width > 0`, `kappa`
    /// in (0, 1], input scales > 0, `dz_filter_cutoff >= 0`, `w_max >= 0`, `0 <= leakage < 1/T`.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.fosta().validate()?;
        require_positive("rho", self.rho)?;
        require_non_negative("gamma", self.gamma)?;
        require_positive("nn_width", self.nn_width)?;
        require_half_open("kappa", self.kappa, 0.0, 1.0)?;
        require_positive("nn_input_scale_z", self.nn_input_scale_z)?;
        require_positive("nn_input_scale_dz", self.nn_input_scale_dz)?;
        require_non_negative("dz_filter_cutoff", self.dz_filter_cutoff)?;
        require_non_negative("w_max", self.w_max)?;
        require_non_negative("leakage", self.leakage)?;
        let limit = 1.0 / self.fosta.common.sample_period;
        if self.leakage >= limit {
            return Err(ParamError {
                name: "leakage",
                value: self.leakage,
                expected: format!("in [0, {limit}) 1/s (below 1/sample_period, for the Euler update)"),
            });
        }
        Ok(())
    }
}

/// The ANN-FSA controller: a [`Fosta`] core plus the adaptive network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AnnFsa {
    params: AnnFsaParams,
    fosta: Fosta,
    weights: NnVector,
    z_history: ErrorHistory,
    /// The (filtered) z' of the last sample.
    dz: f64,
    /// `1 - e^(-2 pi f_c T)` (unused when the filter is off).
    filter_gain: f64,
}

impl AnnFsa {
    /// Validates the parameters and builds the FOSTA core; W(0) = 0.
    pub fn new(params: AnnFsaParams) -> Result<Self, ParamError> {
        params.validate()?;
        let fosta = Fosta::new(params.fosta())?;
        let filter_gain = -(-2.0 * PI * params.dz_filter_cutoff * params.fosta.common.sample_period).exp_m1();
        Ok(AnnFsa {
            params,
            fosta,
            weights: NnVector::zeros(),
            z_history: ErrorHistory::default(),
            dz: 0.0,
            filter_gain,
        })
    }

    /// The parameters this controller was built with.
    pub fn params(&self) -> &AnnFsaParams {
        &self.params
    }

    /// The weights `W_k` the next sample will use.
    pub fn weights(&self) -> &NnVector {
        &self.weights
    }

    /// The FOSTA core.
    pub fn fosta(&self) -> &Fosta {
        &self.fosta
    }

    /// `min(1/(2 sqrt|z|), kappa / (T gamma ||h||^2))`; 0 when `gamma = 0` or `h = 0`.
    fn phi1_slope(&self, z: f64, hh: f64) -> f64 {
        let p = &self.params;
        if p.gamma > 0.0 && hh > 0.0 {
            (0.5 / z.abs().sqrt()).min(p.kappa / (p.fosta.common.sample_period * p.gamma * hh))
        } else {
            0.0
        }
    }

    /// `W_{k+1}` from `W_k`, `h(x_k)`, `z_k` and `omega_k` (explicit Euler, then projection).
    fn adapted(&self, h: &NnVector, z: f64, omega: f64) -> NnVector {
        let p = &self.params;
        let drive = (1.0 + p.rho) * phi2(z) - self.phi1_slope(z, h.norm_squared()) * omega;
        let mut w =
            self.weights + (h * (p.gamma * drive) - self.weights * p.leakage) * p.fosta.common.sample_period;
        if p.w_max > 0.0 {
            let norm = w.norm();
            if norm > p.w_max {
                w *= p.w_max / norm;
            }
        }
        w
    }
}

impl Controller for AnnFsa {
    fn step(&mut self, s: &Sample) -> Result<Command, StepError> {
        let terms = self.fosta.evaluate(s)?;
        let p = &self.params;
        let mut z_history = self.z_history;
        let dz_raw = z_history.difference(terms.z, p.fosta.common.sample_period);
        let dz =
            if p.dz_filter_cutoff > 0.0 { self.dz + self.filter_gain * (dz_raw - self.dz) } else { dz_raw };
        let h = gaussian_basis([terms.z * p.nn_input_scale_z, dz * p.nn_input_scale_dz], p.nn_width);
        let f_hat = self.weights.dot(&h);
        let cmd = self.fosta.command(&terms, -f_hat / terms.b_unit, f_hat);
        check_command(&cmd)?;
        let weights = self.adapted(&h, terms.z, terms.omega);
        if let Some(w) = weights.iter().find(|w| !w.is_finite()) {
            return Err(StepError::NonFiniteOutput { name: "nn_weights", value: *w });
        }
        self.fosta.commit(&terms);
        self.z_history = z_history;
        self.dz = dz;
        self.weights = weights;
        Ok(cmd)
    }

    fn reset(&mut self) {
        self.fosta.reset();
        self.weights = NnVector::zeros();
        self.z_history = ErrorHistory::default();
        self.dz = 0.0;
    }

    fn check_restored(&self) -> Result<(), String> {
        let fresh = AnnFsa::new(self.params).map_err(|e| format!("ANN_FSA: {e}"))?;
        if fresh.fosta.params() != self.fosta.params()
            || fresh.filter_gain.to_bits() != self.filter_gain.to_bits()
        {
            return Err("ANN_FSA: its FOSTA core or z' filter is not the one its parameters give".into());
        }
        self.fosta.check_restored()?;
        self.z_history.check("ANN_FSA")?;
        let mut values = vec![("z'", self.dz)];
        values.extend(self.weights.iter().map(|w| ("network weight", *w)));
        super::require_finite_state("ANN_FSA", &values)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::fosta::phi1;
    use crate::control::test_support::{run_loop, scan_sample, PlantCase};
    use crate::control::CommonParams;

    #[test]
    fn gamma_zero_is_fosta_bit_for_bit() {
        let p = AnnFsaParams { gamma: 0.0, ..AnnFsaParams::default() };
        let mut ann = AnnFsa::new(p).unwrap();
        let mut fosta = Fosta::new(p.fosta()).unwrap();
        for case in [PlantCase::Perturbed, PlantCase::Nominal] {
            let a = run_loop(&mut ann, case);
            let f = run_loop(&mut fosta, case);
            assert_eq!(a.rms.to_bits(), f.rms.to_bits());
            for (k, (x, y)) in a.commands.iter().zip(&f.commands).enumerate() {
                for (n, u, v) in [
                    ("current", x.current, y.current),
                    ("sliding_variable", x.sliding_variable, y.sliding_variable),
                    ("u_eq", x.u_eq, y.u_eq),
                    ("u_st", x.u_st, y.u_st),
                ] {
                    assert_eq!(u.to_bits(), v.to_bits(), "sample {k}: {n} {u} vs {v}");
                }
                assert_eq!(x.u_nn, 0.0);
                assert_eq!(x.nn_estimate, 0.0);
            }
            assert_eq!(ann.weights(), &NnVector::zeros());
            assert_eq!(ann.fosta(), &fosta);
            ann.reset();
            fosta.reset();
        }
    }

    /// Recomputes z, z' and the weights of two samples from the formulas of `docs/model.md`
    /// §4.6 and §4.7.
    fn hand_check(p: AnnFsaParams, e0: f64, e1: f64) -> (NnVector, NnVector, bool) {
        let (t, l) = (p.fosta.common.sample_period, p.fosta.length_unit);
        let mut ann = AnnFsa::new(p).unwrap();
        let beta = 1.0 - p.fosta.eta;
        let sig = |x: f64| x.signum() * x.abs().powf(p.fosta.sig_exponent);
        let sgn = |x: f64| {
            if x > 0.0 {
                1.0
            } else if x < 0.0 {
                -1.0
            } else {
                0.0
            }
        };
        let basis = |x: [f64; 2]| {
            NnVector::from_fn(|j, _| {
                let c = NN_CENTRES[j];
                (-((x[0] - c[0]).powi(2) + (x[1] - c[1]).powi(2)) / (2.0 * p.nn_width.powi(2))).exp()
            })
        };
        let slope = |z: f64, h: &NnVector| {
            let raw = 1.0 / (2.0 * z.abs().sqrt());
            let cap = p.kappa / (t * p.gamma * h.norm_squared());
            (raw.min(cap), cap < raw)
        };
        // Sample 0: e' = 0, z' = 0, omega_0 = 0, W_0 = 0.
        let c0 = ann.step(&Sample { position_measured: e0, ..Default::default() }).unwrap();
        let (el0, el1) = (e0 / l, e1 / l);
        let i0 = t.powf(beta) * sig(el0);
        let z0 = p.fosta.alpha1 * i0 + p.fosta.alpha2 * el0;
        assert!((c0.sliding_variable - z0).abs() <= 1e-14 * z0.abs());
        let h0 = basis([z0 * p.nn_input_scale_z, 0.0]);
        let (s0, _) = slope(z0, &h0);
        let omega0 = 0.0;
        let project =
            |w: NnVector| if p.w_max > 0.0 && w.norm() > p.w_max { w * (p.w_max / w.norm()) } else { w };
        let w1 = project(t * p.gamma * ((1.0 + p.rho) * 0.5 * sgn(z0) - s0 * omega0) * h0);
        assert_eq!(c0.nn_estimate, 0.0, "u_0 uses W_0 = 0");
        // Sample 1: omega_1 = -T h2 sgn(z0)/2, I_1 = T^beta (g_1 + beta g_0).
        let c1 = ann.step(&Sample { position_measured: e1, ..Default::default() }).unwrap();
        let de1 = (e1 - e0) / t / l;
        let i1 = t.powf(beta) * (sig(el1) + beta * sig(el0));
        let z1 = de1 + p.fosta.alpha1 * i1 + p.fosta.alpha2 * el1;
        assert!((c1.sliding_variable - z1).abs() <= 1e-12 * z1.abs());
        let dz_raw = (z1 - z0) / t;
        let dz = if p.dz_filter_cutoff > 0.0 {
            (1.0 - (-2.0 * PI * p.dz_filter_cutoff * t).exp()) * dz_raw
        } else {
            dz_raw
        };
        let h1 = basis([z1 * p.nn_input_scale_z, dz * p.nn_input_scale_dz]);
        let f_hat = w1.dot(&h1);
        assert!(
            (c1.nn_estimate - f_hat).abs() <= 1e-12 * f_hat.abs(),
            "u_1 uses W_1: {} vs {f_hat}",
            c1.nn_estimate
        );
        assert!((c1.u_nn + f_hat * l / p.fosta.common.b_nominal).abs() <= 1e-12 * c1.u_nn.abs());
        let omega1 = -t * p.fosta.h2 * 0.5 * sgn(z0);
        let (s1, capped) = slope(z1, &h1);
        let w2 = w1 + t * (p.gamma * ((1.0 + p.rho) * 0.5 * sgn(z1) - s1 * omega1) * h1 - p.leakage * w1);
        (project(w2), *ann.weights(), capped)
    }

    #[test]
    fn first_weight_update_by_hand() {
        // e0 = 3 um: z0 = alpha2 e0 + alpha1 T^(1/2) sqrt(e0) = 0.525 + 1.732e-6 mm/s > 0,
        // omega_0 = 0, so W_1 = T gamma (1 + rho) Phi2(z0) h(x_0) = 6e-4 h([z0, 0]).
        let mut c = AnnFsa::new(AnnFsaParams::default()).unwrap();
        let cmd = c.step(&Sample { position_measured: 3e-6, ..Default::default() }).unwrap();
        let z0 = 0.525 + 0.001 * (1e-3f64 * 3e-3).sqrt();
        assert!((cmd.sliding_variable - z0).abs() < 1e-15);
        let w1 = 6e-4 * gaussian_basis([z0, 0.0], 50.0);
        assert!((c.weights() - w1).norm() < 1e-18, "{} vs {w1}", c.weights());
    }

    #[test]
    fn adaptive_law_matches_a_hand_computed_step() {
        // Paper's gains, e0 = e1 = 3 um: z1 ~ z0 = 0.525 mm/s, z' ~ 0, so h(x_1) ~ 1 and
        // W_2 ~ W_1 + T (0.6 + 0.015/(2 sqrt z1)) h: uncapped Phi1' = 1/(2 sqrt|z|).
        let (want, got, capped) = hand_check(AnnFsaParams::default(), 3e-6, 3e-6);
        assert!(!capped);
        assert!((want - got).norm() <= 1e-13 * want.norm(), "{want} vs {got}");
        let rough = 1e-3 * (0.6 + (0.6 + 0.015 / (2.0 * 0.525f64.sqrt())));
        assert!((want[2] - rough).abs() < 1e-5, "{want}");
        // e1 = -2 um: z1 < 0 with omega_1 < 0, the two terms of the drive have opposite
        // signs; z' = -5.8e3 mm/s^2 is scaled into the basis' range.
        let p = AnnFsaParams { nn_input_scale_dz: 1e-3, ..AnnFsaParams::default() };
        let (want, got, _) = hand_check(p, 3e-6, -2e-6);
        assert!((want - got).norm() <= 1e-12 * want.norm(), "{want} vs {got}");
        assert!(want.norm() < 1e-4, "W_2 ~ W_1 - T 0.6 h ~ 0: {want}");
        // Cap active (large gamma), with leakage, filter, projection and input scaling.
        let p = AnnFsaParams {
            gamma: 1e4,
            leakage: 3.0,
            dz_filter_cutoff: 20.0,
            nn_input_scale_z: 0.5,
            nn_input_scale_dz: 0.01,
            nn_width: 2.0,
            ..AnnFsaParams::default()
        };
        let (want, got, capped) = hand_check(p, 3e-6, 4e-6);
        assert!(capped, "1/(2 sqrt|z|) > kappa/(T gamma ||h||^2)");
        assert!((want - got).norm() <= 1e-13 * want.norm(), "{want} vs {got}");
        let (want, got, _) = hand_check(AnnFsaParams { w_max: 0.05, ..p }, 3e-6, 4e-6);
        assert!((want - got).norm() <= 1e-13 * want.norm() && (got.norm() - 0.05).abs() < 1e-15, "{got}");
    }

    #[test]
    fn basis_is_flat_with_the_paper_width() {
        let h = gaussian_basis([0.0, 0.0], 50.0);
        assert!(h.iter().all(|v| (0.988..=1.0).contains(v)), "{h}");
        assert_eq!(h[2], 1.0);
        assert!((h[4] - (-58.0f64 / 5000.0).exp()).abs() < 1e-16);
        let narrow = gaussian_basis([1.0, 3.0], 1.0);
        assert_eq!(narrow[3], 1.0);
        assert!(narrow[0] < 1e-20);
    }

    #[test]
    fn theorem_helpers() {
        let p = AnnFsaParams::paper();
        assert!((p.theorem_h2() - 100.24).abs() < 1e-12);
        assert!(!p.h2_satisfies_theorem());
        assert!(p.h1_satisfies_theorem());
        assert!(p
            .theorem_warning()
            .unwrap()
            .contains("h2 = 30 differs from Theorem 1's h2 = rho^2 + rho (1 + h1) = 100.24:"));
        let t = AnnFsaParams::theorem();
        assert!(t.h2_satisfies_theorem() && t.theorem_warning().is_none());
        assert!((theorem_h1_min(0.2) - 0.82).abs() < 1e-15);
        let g = p.theorem_region_gain().unwrap();
        assert!((g - ((999.8f64).sqrt() - 1.2)).abs() < 1e-12, "{g}");
        assert!(AnnFsaParams { fosta: FostaParams { h1: 0.3, ..p.fosta }, ..p }
            .theorem_region_gain()
            .is_none());
        assert!(AnnFsaParams { fosta: FostaParams { h1: 0.3, ..t.fosta }, ..t }
            .theorem_warning()
            .unwrap()
            .contains("below"));
        // phi1 of the core, for completeness of the law: Phi1(-4) = -2.
        assert_eq!(phi1(-4.0), -2.0);
    }

    #[test]
    fn tracks_the_scan_on_the_nominal_and_the_perturbed_plant() {
        // Measured: nominal 1.121 um RMS / 1.79 um peak (the network barely moves on the exact
        // model), perturbed 1.491 um / 2.68 um (FOSTA: 1.494 um), theorem preset (h2 = 100.24)
        // perturbed 1.354 um / 2.63 um.
        let mut c = AnnFsa::new(AnnFsaParams::default()).unwrap();
        let nominal = run_loop(&mut c, PlantCase::Nominal);
        c.reset();
        let perturbed = run_loop(&mut c, PlantCase::Perturbed);
        let mut t = AnnFsa::new(AnnFsaParams::theorem()).unwrap();
        let theorem = run_loop(&mut t, PlantCase::Perturbed);
        println!("ANN-FSA: nominal {:.3e} / {:.3e}", nominal.rms, nominal.peak);
        println!(
            "ANN-FSA: perturbed {:.3e} / {:.3e}, |W| {:.3e}",
            perturbed.rms,
            perturbed.peak,
            c.weights().norm()
        );
        println!("ANN-FSA, theorem preset: perturbed {:.3e} / {:.3e}", theorem.rms, theorem.peak);
        assert!(nominal.rms < 1.6e-6 && nominal.peak < 2.7e-6, "nominal {} {}", nominal.rms, nominal.peak);
        assert!(
            perturbed.rms < 2.2e-6 && perturbed.peak < 4e-6,
            "perturbed {} {}",
            perturbed.rms,
            perturbed.peak
        );
        assert!(theorem.rms < 2e-6 && theorem.peak < 4e-6, "theorem {} {}", theorem.rms, theorem.peak);
        // The weights adapted (the network is active) and stayed bounded.
        assert!(c.weights().norm() > 0.1 && c.weights().norm() < 100.0, "{}", c.weights());
    }

    #[test]
    fn projection_bounds_the_weights() {
        let p = AnnFsaParams { w_max: 0.02, ..AnnFsaParams::default() };
        let mut c = AnnFsa::new(p).unwrap();
        let mut free = AnnFsa::new(AnnFsaParams::default()).unwrap();
        for k in 0..3000 {
            let s = scan_sample(k, 5e-6);
            c.step(&s).unwrap();
            free.step(&s).unwrap();
            assert!(c.weights().norm() <= 0.02 * (1.0 + 1e-15));
        }
        assert!(
            free.weights().norm() > 0.1,
            "without projection the weights grow: {}",
            free.weights().norm()
        );
    }

    #[test]
    fn leakage_alone_decays_the_weights() {
        // gamma = 0 leaves only -sigma W: W_{k+1} = (1 - T sigma) W_k.
        let p = AnnFsaParams { gamma: 0.0, leakage: 10.0, ..AnnFsaParams::default() };
        let mut c = AnnFsa::new(p).unwrap();
        c.weights = NnVector::repeat(0.1);
        c.step(&scan_sample(500, 3e-6)).unwrap();
        let want = NnVector::repeat(0.1) + (NnVector::zeros() - NnVector::repeat(0.1) * 10.0) * 1e-3;
        assert_eq!(c.weights, want);
        assert!((c.weights[0] - 0.099).abs() < 1e-16);
    }

    #[test]
    fn nan_input_is_an_error_and_changes_nothing() {
        let mut c = AnnFsa::new(AnnFsaParams::default()).unwrap();
        for k in 0..50 {
            c.step(&scan_sample(k, 2e-6)).unwrap();
        }
        let before = c.clone();
        let mut s = scan_sample(50, 2e-6);
        s.position_measured = f64::NAN;
        assert!(matches!(c.step(&s), Err(StepError::NonFiniteInput { name: "position_measured", .. })));
        assert_eq!(c, before);
        s = scan_sample(50, 2e-6);
        s.reference_acceleration = f64::INFINITY;
        assert!(matches!(c.step(&s), Err(StepError::NonFiniteInput { name: "reference_acceleration", .. })));
        assert_eq!(c, before);
        let huge = Sample { position_measured: 1e306, ..Default::default() };
        assert!(matches!(c.step(&huge), Err(StepError::NonFiniteOutput { .. })));
        assert_eq!(c, before);
    }

    #[test]
    fn reset_returns_to_the_initial_state() {
        let p = AnnFsaParams { dz_filter_cutoff: 50.0, ..AnnFsaParams::default() };
        let fresh = AnnFsa::new(p).unwrap();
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
        let d = AnnFsaParams::default();
        let c = d.fosta.common;
        let cases = [
            (AnnFsaParams { fosta: FostaParams { eta: 0.0, ..d.fosta }, ..d }, "eta"),
            (AnnFsaParams { fosta: FostaParams { eta: 1.5, ..d.fosta }, ..d }, "eta"),
            (AnnFsaParams { fosta: FostaParams { sig_exponent: 0.0, ..d.fosta }, ..d }, "sig_exponent"),
            (AnnFsaParams { fosta: FostaParams { sig_exponent: 2.0, ..d.fosta }, ..d }, "sig_exponent"),
            (AnnFsaParams { fosta: FostaParams { alpha1: -1.0, ..d.fosta }, ..d }, "alpha1"),
            (AnnFsaParams { fosta: FostaParams { alpha2: 0.0, ..d.fosta }, ..d }, "alpha2"),
            (AnnFsaParams { fosta: FostaParams { h1: 0.0, ..d.fosta }, ..d }, "h1"),
            (AnnFsaParams { fosta: FostaParams { h2: -1.0, ..d.fosta }, ..d }, "h2"),
            (AnnFsaParams { fosta: FostaParams { length_unit: 0.0, ..d.fosta }, ..d }, "length_unit"),
            (AnnFsaParams { rho: 0.0, ..d }, "rho"),
            (AnnFsaParams { rho: -0.2, ..d }, "rho"),
            (AnnFsaParams { gamma: -1e-9, ..d }, "gamma"),
            (AnnFsaParams { gamma: f64::NAN, ..d }, "gamma"),
            (AnnFsaParams { nn_width: 0.0, ..d }, "nn_width"),
            (AnnFsaParams { nn_width: -50.0, ..d }, "nn_width"),
            (AnnFsaParams { kappa: 0.0, ..d }, "kappa"),
            (AnnFsaParams { kappa: 1.5, ..d }, "kappa"),
            (AnnFsaParams { nn_input_scale_z: 0.0, ..d }, "nn_input_scale_z"),
            (AnnFsaParams { nn_input_scale_dz: -1.0, ..d }, "nn_input_scale_dz"),
            (AnnFsaParams { dz_filter_cutoff: -1.0, ..d }, "dz_filter_cutoff"),
            (AnnFsaParams { w_max: -1.0, ..d }, "w_max"),
            (AnnFsaParams { leakage: -1.0, ..d }, "leakage"),
            (AnnFsaParams { leakage: 1000.0, ..d }, "leakage"),
            (
                AnnFsaParams {
                    fosta: FostaParams { common: CommonParams { sample_period: 0.0, ..c }, ..d.fosta },
                    ..d
                },
                "sample_period",
            ),
            (
                AnnFsaParams {
                    fosta: FostaParams { common: CommonParams { b_nominal: f64::NAN, ..c }, ..d.fosta },
                    ..d
                },
                "B_nominal",
            ),
            (
                AnnFsaParams {
                    fosta: FostaParams { common: CommonParams { a_nominal: f64::NAN, ..c }, ..d.fosta },
                    ..d
                },
                "A_nominal",
            ),
            (
                AnnFsaParams {
                    fosta: FostaParams { common: CommonParams { current_limit: 0.0, ..c }, ..d.fosta },
                    ..d
                },
                "current_limit",
            ),
        ];
        for (p, name) in cases {
            let err = AnnFsa::new(p).unwrap_err();
            assert_eq!(err.name, name, "{err}");
        }
        let ok =
            AnnFsaParams { gamma: 0.0, kappa: 1.0, leakage: 999.0, w_max: 1.0, dz_filter_cutoff: 1e6, ..d };
        assert!(AnnFsa::new(ok).is_ok());
    }

    #[test]
    fn serde_round_trip_continues_identically_with_a_fixed_size() {
        let p = AnnFsaParams { dz_filter_cutoff: 100.0, ..AnnFsaParams::default() };
        let mut c = AnnFsa::new(p).unwrap();
        for k in 0..10 {
            c.step(&scan_sample(k, 1e-7 * k as f64)).unwrap();
        }
        let early = postcard::to_allocvec(&c).unwrap();
        for k in 10..10_000 {
            c.step(&scan_sample(k, 1e-6 * (k as f64 * 0.01).sin())).unwrap();
        }
        let late = postcard::to_allocvec(&c).unwrap();
        assert_eq!(early.len(), late.len());
        let mut back: AnnFsa = postcard::from_bytes(&late).unwrap();
        assert_eq!(back, c);
        for k in 10_000..10_200 {
            let s = scan_sample(k, 2e-6 * (k as f64 * 0.02).cos());
            assert_eq!(back.step(&s).unwrap(), c.step(&s).unwrap());
        }
        assert_eq!(back, c);
    }
}
