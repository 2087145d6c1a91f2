//! The PMLSM wafer stage (`docs/model.md` §2, paper eqs. 1-4 with the unmodelled effects).
//!
//! ```text
//! M p'' = Ke i_sat - Kv p' - Fc tanh(p'/v_c) - F_ripple(p, i_sat) - F_cable(p) + M d_ext(t) + F_ext
//! i_sat    = clamp(i, -i_max, +i_max)
//! F_ripple = F_cog sin(2 pi p / tau) + k_r Ke i_sat sin(4 pi p / tau + 0.7)
//! F_cable  = F_0 + k_c p
//! d_ext(t) = a_d sin(2 pi f_d t)
//! y        = quantize(p + n_k, q),  n_k ~ N(0, sigma^2),  k = floor(t / T_s)
//! ```
//!
//! # Integration
//!
//! [`Plant::advance_to`] integrates from the plant's time to a communication point with the
//! input held, on the time grid `t_0 + j h_s` (`h_s` = `integrator_step`, j an integer): a
//! communication point within [`INSTANT_TOLERANCE`] substeps of a grid point is that grid
//! point, so the result depends only on the grid points covered, not on how a master rounds
//! its time (`t = n h`, `t` accumulated by adding `h`, a nanosecond grid: bit-identical).
//! Two integrators ([`Integrator`]):
//!
//! * **DOPRI5** (default): the Dormand-Prince 5(4) embedded pair with local extrapolation
//!   (J. R. Dormand, P. J. Prince, "A family of embedded Runge-Kutta formulae", J. Comput.
//!   Appl. Math. 6 (1980) 19-26; coefficients as in Hairer, Norsett, Wanner, *Solving
//!   Ordinary Differential Equations I*, 2nd ed., Table II.5.2; see [`dopri5`]). Each call
//!   integrates from its start to its end exactly (the last step is cut to land on it).
//!   The step is accepted when the embedded error estimate `max(|dp|, |dv| * 1 s)` is at
//!   most `integrator_tolerance` (a velocity error is weighted by 1 s, the order of the
//!   time it takes to become a position error: `M / Kv` = 0.7 s). Step-size control:
//!   after an accepted step the next is `h * fac`, `fac = min(0.9 err^(-1/5), 5)`
//!   (`err` the estimate over the tolerance; `err^(-1/5)` by one Newton step, to 2 %),
//!   within a call bounded by Gustafsson's predictive factor `fac * (h / h_prev) *
//!   (err_prev / err)^(1/5)` (`h_prev`, `err_prev >= 0.01` the step before; not below
//!   0.2) and at most 1 right after a rejection (K. Gustafsson, "Control-theoretic
//!   techniques for stepsize selection in implicit Runge-Kutta methods", ACM TOMS 20 (1994)
//!   496-517; Hairer, Wanner, *Solving ODEs II*, IV.8): towards a velocity reversal the
//!   error grows faster than `h^5`, and the plain controller would be rejected every other
//!   step; a rejected step is retried with `h * max(0.9 err^(-1/5), 0.2)`. The first trial
//!   step of a call is the last proposal (part of the state, so a restored state continues
//!   alike), at most the call's span. Steps are at least `max(h_s / 100, span * 1e-4)`
//!   (such a step is accepted whatever its error: this bounds the work of one call to about
//!   10^4 steps, as with parameters at the ends of their ranges, where no step meets the
//!   tolerance; it never binds on the scan's 1 ms steps, but a single call spanning a
//!   velocity reversal and longer than 10 ms may be less accurate than the tolerance). The
//!   step sequence is thus a function of the state and of the grid points only. Away from
//!   the velocity reversals one step covers a 1 ms communication step (7 evaluations: the
//!   input changes at each communication point, so the FSAL stage is not reused across
//!   them); the Coulomb friction's tanh (a transition over `v_c / |p''|` = 0.2 ms at
//!   0.5 m/s^2) takes 10-30 steps per reversal, and the reversals of a stage held at a
//!   standstill by the controller (ANN-FSA, FOSTA) take 70 % of the evaluations of a scan.
//!   Higher-order pairs do not pay here: at the same tolerance and with the plain
//!   controller, DOP853 (Hairer, Norsett, Wanner I, II.10) and Verner's efficient 6(5) and
//!   7(6) pairs take 12.3, 9.6 and 10.3 evaluations per 1 ms on PID's current (DOPRI5:
//!   8.4) and 21.9, 21.6 and 18.8 on ANN-FSA's (DOPRI5: 17.5): the tanh's transitions bound
//!   every pair's step, and a call of one step costs the higher-order pairs more stages.
//!   The predictive control takes DOPRI5 to 16.7 on ANN-FSA's. Hand-written rather than a
//!   crate:
//!   ODE crates (`ode_solvers`, `differential-equations`) allocate their output and own
//!   the time loop, while here a call must allocate nothing, land exactly on the
//!   communication point and keep its step proposal in the FMU state.
//! * **RK4**: the classical Runge-Kutta method with fixed substeps `h_s` between grid
//!   points (a shortened one from or to a point off the grid): the plant's first
//!   integrator, kept for comparison.
//!
//! **Accuracy** (`tests/plant_integrator.rs`): fed the current trace that each controller
//! produces in the closed loop over the whole scan (6.796 s), with and without the Case 2
//! disturbance, the true position with DOPRI5 at the default tolerance (1e-13) stays within
//! 1e-11 m of a reference solution (RK4 at 1e-6 s with compensated summation; its own
//! error, by Richardson against 2e-6 s, is below 1e-18 m) at every communication point:
//! at most 1.2e-13 m (FOSTA, Case 2), 8.6e-14 m for ANN-FSA, 4.1e-14 m for PID and SMC.
//! It takes 1.2-2.4 accepted steps per 1 ms (PID 8,145 per scan, ANN-FSA 16,244) and
//! 0.02-0.23 rejected ones. The first integrator, RK4 at 1e-4 s (67,960 substeps), is
//! 5e-13 to 2.6e-11 m off: outside the budget for ANN-FSA. The tolerance has a margin, but
//! not a factor 10: at 1e-12 the scan's errors stay below about 2e-12 m, but a smoother input
//! (the current held 6 ms) drifts to 1.7e-11 m, as the local errors of 6796 steps add up.
//!
//! **Independence of the communication step**: the position at a communication point does
//! not depend on how a master cut time into steps (1 ms, 1.5 ms, 0.4 ms, a random mix of
//! multiples of 0.1 ms) by more than 2e-11 m over the scan (twice the error budget: each
//! cut is within the budget of the same reference); measured: at most 2.9e-13 m.
//! Bit-identical for one cut whatever the master's float representation of t.
//!
//! # Evaluation
//!
//! The stages of a step are evaluated one after the other (each needs the last), so an
//! evaluation's cost is its latency. The input is held over a call, so the constant part
//! of the force (`Ke i_sat - F_0 + F_ext`, divided by M) and the ripple's coefficients are
//! computed once per call. The ripple at a stage comes from a base near it: with `x0` the
//! base's phase `2 pi p_0 / tau` and `x` the stage's offset from it,
//!
//! ```text
//! F_ripple / M = A cos x + B sin x + C cos 2x + D sin 2x
//! A, B = F_cog (sin x0, cos x0) / M
//! C, D = (k_r Ke i_sat / M) (sin(2 x0 + 0.7), cos(2 x0 + 0.7))
//! ```
//!
//! (angle addition), a polynomial in `x` of degree 7 (Taylor; evaluated by Estrin's scheme;
//! remainder below 1e-18 m/s^2 for `|x| <= 1/80`) whose coefficients come
//! from one `sin_cos(x0)` per base; a stage further away takes `sin_cos` itself. A step
//! keeps the base of the step before while its start is within 0.003 rad of it (a stage
//! at rest or slow, as at a standstill, needs no new one), and the `sin_cos` of the
//! position at a communication point is shared by the acceleration output and the next
//! call's first step. In the force, the terms of the position come first and those of the
//! velocity last: a stage's position is known before its velocity. The disturbance's phase
//! at the stages `t + c_i h` of a step comes from one `sin_cos(2 pi f_d t)` per step and
//! the cached `sin_cos(2 pi f_d c_i h)` (angle addition; recomputed only when h changes).
//! Terms that are zero (no ripple, no Coulomb friction, no disturbance) are skipped;
//! `tanh` is one `exp` (absolute error a few 1e-16, far below the integrator's);
//! `tanh(v / v_c)` is +-1 exactly beyond |v / v_c| = 20, where the call is skipped.
//!
//! # Sensor noise
//!
//! The noise of sensor sample `k` is a function of `(seed, k)` only: a SplitMix64 stream
//! (G. Steele, D. Lea, C. Flood, "Fast splittable pseudorandom number generators", OOPSLA
//! 2014) started from a hash of `(seed, k)` (two rounds of SplitMix64's finaliser), drawn
//! through rand_distr's ziggurat `StandardNormal`: about one 64-bit draw per sample, and no
//! state, so readings do not depend on the communication step.

use crate::control::{require_non_negative, require_positive, ParamError};
use crate::grid::INSTANT_TOLERANCE;
#[cfg(not(feature = "std"))]
use crate::math::Float;
use alloc::{format, string::String};
use core::f64::consts::PI;
use nalgebra::Vector2;
use rand::{Rng, RngCore};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// The integrator (the `integrator` Enumeration of the FMU).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Integrator {
    /// Classical RK4 with fixed substeps `integrator_step`.
    Rk4 = 1,
    /// Dormand-Prince 5(4) with error control to `integrator_tolerance`.
    Dopri5 = 2,
}

impl Integrator {
    /// From the Enumeration value.
    pub fn from_value(v: i32) -> Result<Self, String> {
        match v {
            1 => Ok(Integrator::Rk4),
            2 => Ok(Integrator::Dopri5),
            _ => Err(format!("parameter integrator = {v} is out of range; expected 1 (RK4) or 2 (DOPRI5)")),
        }
    }
}

/// Plant parameters (`docs/model.md` §2.2 defaults: the nominal model is wrong by
/// delta_A = +0.3, delta_B = -0.15).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlantParams {
    /// Moving mass M [kg].
    pub mass: f64,
    /// Force constant Ke [N/A].
    pub force_constant: f64,
    /// Viscous friction Kv [N s/m].
    pub viscous_friction: f64,
    /// Coulomb friction Fc [N].
    pub coulomb_friction: f64,
    /// Velocity scale v_c of the smoothed Coulomb friction [m/s].
    pub coulomb_velocity: f64,
    /// Cogging amplitude F_cog [N].
    pub cogging_force: f64,
    /// Relative ripple k_r [-].
    pub ripple_factor: f64,
    /// Magnet pitch tau [m].
    pub magnet_pitch: f64,
    /// Cable force offset F_0 [N].
    pub cable_force: f64,
    /// Cable stiffness k_c [N/m].
    pub cable_stiffness: f64,
    /// Disturbance amplitude a_d [m/s^2].
    pub disturbance_amplitude: f64,
    /// Disturbance frequency f_d [Hz].
    pub disturbance_frequency: f64,
    /// Amplifier saturation i_max [A].
    pub current_limit: f64,
    /// Quantisation step q [m] (0: none).
    pub sensor_resolution: f64,
    /// Noise standard deviation sigma [m] (0: none).
    pub sensor_noise: f64,
    /// Noise seed.
    pub noise_seed: u64,
    /// Sensor sample period T_s [s].
    pub sensor_period: f64,
    /// The integrator.
    pub integrator: Integrator,
    /// Time grid h_s [s]: the RK4 substep; communication points snap to it.
    pub integrator_step: f64,
    /// DOPRI5: the accepted local error estimate max(|dp|, |dv| * 1 s) per step [m].
    pub integrator_tolerance: f64,
    /// p(0) [m].
    pub initial_position: f64,
    /// p'(0) [m/s].
    pub initial_velocity: f64,
}

impl Default for PlantParams {
    fn default() -> Self {
        PlantParams {
            mass: 10.0,
            force_constant: 33.2554,
            viscous_friction: 14.196,
            coulomb_friction: 0.2,
            coulomb_velocity: 1e-4,
            cogging_force: 0.5,
            ripple_factor: 0.02,
            magnet_pitch: 0.024,
            cable_force: 1.0,
            cable_stiffness: 50.0,
            disturbance_amplitude: 0.0,
            disturbance_frequency: 1.0,
            current_limit: 3.0,
            sensor_resolution: 1e-9,
            sensor_noise: 1e-9,
            noise_seed: 1,
            sensor_period: 1e-3,
            integrator: Integrator::Dopri5,
            integrator_step: 1e-4,
            integrator_tolerance: 1e-13,
            initial_position: 0.0,
            initial_velocity: 0.0,
        }
    }
}

impl PlantParams {
    /// The purely linear plant `M p'' = Ke i - Kv p'`: friction, ripple, cable, disturbance,
    /// noise and quantisation off, saturation far away.
    pub fn linear() -> Self {
        PlantParams {
            coulomb_friction: 0.0,
            cogging_force: 0.0,
            ripple_factor: 0.0,
            cable_force: 0.0,
            cable_stiffness: 0.0,
            sensor_resolution: 0.0,
            sensor_noise: 0.0,
            current_limit: 1e9,
            ..Default::default()
        }
    }

    /// Checks every parameter; the error names it and the valid range.
    pub fn validate(&self) -> Result<(), ParamError> {
        require_positive("mass", self.mass)?;
        require_positive("force_constant", self.force_constant)?;
        for (name, v) in [
            ("viscous_friction", self.viscous_friction),
            ("cable_force", self.cable_force),
            ("cable_stiffness", self.cable_stiffness),
            ("disturbance_amplitude", self.disturbance_amplitude),
            ("initial_position", self.initial_position),
            ("initial_velocity", self.initial_velocity),
        ] {
            if !v.is_finite() {
                return Err(ParamError { name, value: v, expected: "finite".into() });
            }
        }
        require_non_negative("coulomb_friction", self.coulomb_friction)?;
        require_positive("coulomb_velocity", self.coulomb_velocity)?;
        require_non_negative("cogging_force", self.cogging_force)?;
        require_non_negative("ripple_factor", self.ripple_factor)?;
        require_positive("magnet_pitch", self.magnet_pitch)?;
        require_non_negative("disturbance_frequency", self.disturbance_frequency)?;
        require_positive("current_limit", self.current_limit)?;
        require_non_negative("sensor_resolution", self.sensor_resolution)?;
        require_non_negative("sensor_noise", self.sensor_noise)?;
        require_positive("sensor_period", self.sensor_period)?;
        require_positive("integrator_step", self.integrator_step)?;
        require_positive("integrator_tolerance", self.integrator_tolerance)
    }
}

/// Coefficients of the Dormand-Prince 5(4) pair (Hairer, Norsett, Wanner, Table II.5.2):
/// nodes `C`, the matrix `A` (row i: the stage i + 1), the 5th-order weights `B` (= the
/// last row of A: FSAL) and `E` = B - B*, the difference to the embedded 4th-order weights.
pub mod dopri5 {
    /// Nodes c_i.
    pub const C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];
    /// a_21.
    pub const A2: [f64; 1] = [1.0 / 5.0];
    /// a_31, a_32.
    pub const A3: [f64; 2] = [3.0 / 40.0, 9.0 / 40.0];
    /// a_41 .. a_43.
    pub const A4: [f64; 3] = [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0];
    /// a_51 .. a_54.
    pub const A5: [f64; 4] = [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0];
    /// a_61 .. a_65.
    pub const A6: [f64; 5] =
        [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0];
    /// b_1 .. b_6 (b_7 = 0): the 5th-order solution, also a_71 .. a_76.
    pub const B: [f64; 6] = [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0];
    /// e_i = b_i - b*_i, b* = (5179/57600, 0, 7571/16695, 393/640, -92097/339200, 187/2100, 1/40).
    pub const E: [f64; 7] =
        [71.0 / 57600.0, 0.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0, 22.0 / 525.0, -1.0 / 40.0];
}

/// RK4 nodes.
const RK4_C: [f64; 4] = [0.0, 0.5, 0.5, 1.0];

/// The acceleration with the input held: everything that does not change within a call.
#[derive(Debug, Clone, Copy)]
struct Forces {
    /// (Ke i_sat - F_0 + F_ext) / M.
    drive: f64,
    /// Kv / M, k_c / M.
    viscous: f64,
    stiffness: f64,
    /// Fc / M and 1 / v_c (coulomb = 0: no Coulomb term).
    coulomb: f64,
    inv_vc: f64,
    neg_2_inv_vc: f64,
    /// 2 pi / tau; F_cog / M; k_r Ke i_sat / M times cos 0.7 and sin 0.7.
    wavenumber: f64,
    cogging: f64,
    ripple_cos: f64,
    ripple_sin: f64,
    ripple: bool,
    /// a_d and 2 pi f_d (amplitude = 0: no disturbance).
    dist_amplitude: f64,
    dist_omega: f64,
}

impl Forces {
    fn new(p: &PlantParams, i_sat: f64, external_force: f64) -> Self {
        let inv_m = 1.0 / p.mass;
        let r = p.ripple_factor * p.force_constant * i_sat * inv_m;
        let (s07, c07) = 0.7f64.sin_cos();
        let dist_omega = 2.0 * PI * p.disturbance_frequency;
        Forces {
            drive: (p.force_constant * i_sat - p.cable_force + external_force) * inv_m,
            viscous: p.viscous_friction * inv_m,
            stiffness: p.cable_stiffness * inv_m,
            coulomb: p.coulomb_friction * inv_m,
            inv_vc: 1.0 / p.coulomb_velocity,
            neg_2_inv_vc: -2.0 / p.coulomb_velocity,
            wavenumber: 2.0 * PI / p.magnet_pitch,
            cogging: p.cogging_force * inv_m,
            ripple_cos: r * c07,
            ripple_sin: r * s07,
            ripple: p.cogging_force != 0.0 || r != 0.0,
            dist_amplitude: if dist_omega == 0.0 { 0.0 } else { p.disturbance_amplitude },
            dist_omega,
        }
    }

    /// The disturbance acceleration a_d sin(2 pi f_d t) (no sin when a_d = 0: the sine is
    /// not inlined, see [`disturbance_at_stages`]).
    #[inline(always)]
    fn disturbance(&self, t: f64) -> f64 {
        if self.dist_amplitude == 0.0 {
            0.0
        } else {
            self.disturbance_at(t)
        }
    }

    #[inline(never)]
    fn disturbance_at(&self, t: f64) -> f64 {
        self.dist_amplitude * (self.dist_omega * t).sin()
    }

    /// The ripple at `pos`, the base of a step's stages, as a polynomial in the phase
    /// offset (none without ripple).
    #[inline(always)]
    fn base(&self, pos: f64) -> Base {
        if !self.ripple {
            return Base { pos, r: [0.0; 8] };
        }
        self.base_at_phase(pos, (self.wavenumber * pos).sin_cos())
    }

    /// [`Forces::base`] from `(sin, cos)` of the phase `2 pi pos / tau`.
    #[inline(always)]
    fn base_at_phase(&self, pos: f64, (s, c): (f64, f64)) -> Base {
        // F(x0 + d) / M = A cos d + B sin d + C cos 2d + D sin 2d, with
        // sin(2x + 0.7) = sin 2x cos 0.7 + cos 2x sin 0.7 expanded by angle addition.
        let (s2, c2) = (2.0 * s * c, 1.0 - 2.0 * s * s);
        let a = self.cogging * s;
        let b = self.cogging * c;
        let cc = self.ripple_cos * s2 + self.ripple_sin * c2;
        let dd = self.ripple_cos * c2 - self.ripple_sin * s2;
        // The Taylor coefficients of cos d, sin d, cos 2d, sin 2d to d^7.
        let r = [
            a + cc,
            b + 2.0 * dd,
            -(a + 4.0 * cc) * (1.0 / 2.0),
            -(b + 8.0 * dd) * (1.0 / 6.0),
            (a + 16.0 * cc) * (1.0 / 24.0),
            (b + 32.0 * dd) * (1.0 / 120.0),
            -(a + 64.0 * cc) * (1.0 / 720.0),
            -(b + 128.0 * dd) * (1.0 / 5040.0),
        ];
        Base { pos, r }
    }

    /// p'' at position `pos`, velocity `vel`, with the disturbance acceleration `d`; the
    /// ripple from the step's `base` (a stage's position is near it).
    #[inline(always)]
    fn accel(&self, pos: f64, vel: f64, d: f64, base: &Base) -> f64 {
        // The terms of the position first: within a step a stage's position is known before
        // its velocity, so the velocity's terms come last, on the shortest path.
        let mut a = (self.drive + d) - self.stiffness * pos;
        if self.ripple {
            // The base's polynomial in the phase offset x - x0 (Estrin's scheme); its
            // remainder is below 1e-18 m/s^2 for |x - x0| <= RIPPLE_OFFSET; further away,
            // sin_cos itself.
            let x = self.wavenumber * (pos - base.pos);
            if x.abs() <= RIPPLE_OFFSET {
                let r = &base.r;
                let x2 = x * x;
                let x4 = x2 * x2;
                a -= ((r[0] + r[1] * x) + x2 * (r[2] + r[3] * x))
                    + x4 * ((r[4] + r[5] * x) + x2 * (r[6] + r[7] * x));
            } else {
                let (s, c) = (self.wavenumber * pos).sin_cos();
                a -= self.cogging * s
                    + self.ripple_cos * (2.0 * s * c)
                    + self.ripple_sin * (1.0 - 2.0 * s * s);
            }
        }
        a -= self.viscous * vel;
        if self.coulomb != 0.0 {
            // Fc tanh(v / v_c) / M: tanh z = sign(z) (1 - e) / (1 + e), e = exp(-2 |z|), one
            // exp (absolute error a few 1e-16); tanh rounds to +-1 beyond |z| = 19.1.
            if vel.abs() * self.inv_vc > 20.0 {
                a -= self.coulomb.copysign(vel);
            } else {
                // -2 |z| = |v| (-2 / v_c) exactly.
                let e = (vel.abs() * self.neg_2_inv_vc).exp();
                a -= (self.coulomb * ((1.0 - e) / (1.0 + e))).copysign(vel);
            }
        }
        a
    }
}

/// The largest phase offset [rad] from a step's base at which the ripple is the base's
/// polynomial: its remainder is below `(|A| + 2^8 |C|) x^8 / 8! + (|B| + 2^9 |D|) x^9 / 9!`,
/// 4e-18 (|A| + |C| + |B| + |D|) at x = 1/80 (a stage 0.05 mm from the step's start at the
/// default pitch; the scan's stages are within 0.035 mm).
const RIPPLE_OFFSET: f64 = 0.0125;

/// A DOPRI5 step keeps the base of the step before while its start is within this phase
/// offset of it [rad]: with steps of at most 1 ms at the scan's speed (0.035 m/s, offsets
/// up to 0.0092 rad) its stages stay within [`RIPPLE_OFFSET`].
const REBASE_OFFSET: f64 = 0.003;

/// The ripple acceleration about a step's start: `pos` and the coefficients of its
/// polynomial in the phase offset `2 pi (p - pos) / tau`.
#[derive(Debug, Clone, Copy)]
struct Base {
    pos: f64,
    r: [f64; 8],
}

/// `x^(-1/5)` for the step-size factor, relative error below 2 % for positive normal `x`
/// (0 for +inf): a first guess from the bits (`bits(y) = 6/5 bits(1) - bits(x) / 5`, within
/// 8 %) and one Newton step `y <- y (6 - x y^5) / 5` (the relative error e becomes about
/// 3 e^2). It is on the path from one step to the next, so its latency counts: a quarter
/// of `powf`'s. The factor is a heuristic, so it only needs to be deterministic and well
/// within its safety factor 0.9.
#[inline]
fn inv_fifth_root(x: f64) -> f64 {
    if !(x < f64::INFINITY) {
        return 0.0;
    }
    const ONE: u64 = 0x3ff0_0000_0000_0000;
    let y = f64::from_bits(ONE + ONE / 5 - x.to_bits() / 5);
    let y2 = y * y;
    y * ((6.0 - x * (y2 * y2 * y)) * 0.2)
}

/// sin/cos of `omega c_i h` for the stages of one step length (recomputed when h or omega
/// change; not part of the state: it only saves work).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct PhaseCache {
    key: (u64, u64),
    sin: [f64; 7],
    cos: [f64; 7],
}

impl PhaseCache {
    fn update(&mut self, omega: f64, h: f64, nodes: &[f64]) {
        let key = (omega.to_bits(), h.to_bits());
        if self.key == key && self.cos[0] == 1.0 {
            return;
        }
        for (i, c) in nodes.iter().enumerate() {
            let (s, co) = (omega * c * h).sin_cos();
            self.sin[i] = s;
            self.cos[i] = co;
        }
        self.key = key;
    }
}

/// The disturbance accelerations at the stages `t + c_i h` of one step.
#[inline]
fn stage_disturbance(f: &Forces, cache: &mut PhaseCache, t: f64, h: f64, nodes: &[f64], out: &mut [f64]) {
    if f.dist_amplitude == 0.0 {
        out.iter_mut().for_each(|d| *d = 0.0);
    } else {
        disturbance_at_stages(f, cache, t, h, nodes, out);
    }
}

/// [`stage_disturbance`] with a disturbance. Not inlined: `sin_cos` has no side effects,
/// so once inlined the compiler computes it before the test of the amplitude, for every
/// step of a plant without a disturbance (as many calls as steps, a fifth of the plant's
/// instructions in the scan).
#[inline(never)]
fn disturbance_at_stages(f: &Forces, cache: &mut PhaseCache, t: f64, h: f64, nodes: &[f64], out: &mut [f64]) {
    cache.update(f.dist_omega, h, nodes);
    let (s, c) = (f.dist_omega * t).sin_cos();
    for (i, d) in out.iter_mut().enumerate() {
        *d = f.dist_amplitude * (s * cache.cos[i] + c * cache.sin[i]);
    }
}

/// sin and cos of the ripple's phase at the last position they were computed for: the
/// acceleration output at a communication point and the next call's first step share them.
/// Not part of the state (a function of the position; it only saves work), so it never
/// makes two plants unequal.
#[derive(Debug, Clone, Copy, Default)]
struct PhaseMemo {
    valid: bool,
    pos: f64,
    sin: f64,
    cos: f64,
}

impl PartialEq for PhaseMemo {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// The partial derivatives of the acceleration `p'' = f(t, p, p', i, F_ext)`
/// ([`Plant::acceleration_partials`]), with `k = 2 pi / tau`, `phi = 2 k p + 0.7` and
/// `i_sat' = d i_sat / d i` ([`Plant::applied_current_slope`]):
///
/// ```text
/// df/dp     = -(F_cog k cos(k p) + 2 k k_r Ke i_sat cos(phi) + k_c) / M
/// df/dp'    = -(Kv + (Fc / v_c) (1 - tanh^2(p' / v_c))) / M      (0 beyond |p' / v_c| = 20)
/// df/di     = Ke (1 - k_r sin(phi)) i_sat' / M
/// df/dF_ext = 1 / M
/// df/dt     = a_d 2 pi f_d cos(2 pi f_d t)
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Partials {
    /// df/dp [1/s^2].
    pub position: f64,
    /// df/dp' [1/s].
    pub velocity: f64,
    /// df/di [m/(s^2 A)].
    pub current: f64,
    /// df/dF_ext [1/kg].
    pub external_force: f64,
    /// df/dt [m/s^3].
    pub time: f64,
}

/// Counts of the integrator's work since the start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Work {
    /// Accepted steps (RK4: substeps).
    #[serde(with = "postcard::fixint::le")]
    pub steps: u64,
    /// Rejected DOPRI5 steps.
    #[serde(with = "postcard::fixint::le")]
    pub rejected: u64,
    /// Evaluations of the acceleration.
    #[serde(with = "postcard::fixint::le")]
    pub evaluations: u64,
}

/// The plant state and its integrator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plant {
    params: PlantParams,
    /// [p, p'].
    x: Vector2<f64>,
    time: f64,
    /// t_0: the grid is `t_0 + j h_s`.
    start_time: f64,
    current: f64,
    external_force: f64,
    /// DOPRI5: the proposed next step (0: none yet).
    step_hint: f64,
    work: Work,
    #[serde(skip)]
    phases: PhaseCache,
    #[serde(skip)]
    phase: PhaseMemo,
    #[serde(skip)]
    near: NearMemo,
}

/// What [`Plant::near_acceleration`] keeps between evaluations: the forces of the inputs
/// and disturbance they were made for (their bits), and the ripple's base. Like
/// [`PhaseMemo`], not part of the state.
#[derive(Debug, Clone, Copy, Default)]
struct NearMemo {
    at: Option<(NearKey, Forces, Base)>,
}

type NearKey = [u64; 4];

impl PartialEq for NearMemo {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl Plant {
    /// A plant at rest at `initial_position` at time `start_time`.
    pub fn new(params: PlantParams, start_time: f64) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(Plant {
            params,
            x: Vector2::new(params.initial_position, params.initial_velocity),
            time: start_time,
            start_time,
            current: 0.0,
            external_force: 0.0,
            step_hint: 0.0,
            work: Work::default(),
            phases: PhaseCache::default(),
            phase: PhaseMemo::default(),
            near: NearMemo::default(),
        })
    }

    /// The parameters.
    #[inline]
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// The integrator's work since the start.
    pub fn work(&self) -> Work {
        self.work
    }

    /// Changes the tunable disturbance (a_d [m/s^2], f_d [Hz]).
    #[inline]
    pub fn set_disturbance(&mut self, amplitude: f64, frequency: f64) {
        self.params.disturbance_amplitude = amplitude;
        self.params.disturbance_frequency = frequency;
    }

    /// Sets the inputs held during the next [`Plant::advance_to`].
    #[inline]
    pub fn set_inputs(&mut self, current: f64, external_force: f64) {
        self.current = current;
        self.external_force = external_force;
    }

    /// True position p [m].
    #[inline]
    pub fn position(&self) -> f64 {
        self.x[0]
    }

    /// True velocity p' [m/s].
    #[inline]
    pub fn velocity(&self) -> f64 {
        self.x[1]
    }

    /// Time of the state [s].
    #[inline]
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The current after saturation [A].
    #[inline]
    pub fn applied_current(&self) -> f64 {
        self.current.clamp(-self.params.current_limit, self.params.current_limit)
    }

    fn forces(&self) -> Forces {
        Forces::new(&self.params, self.applied_current(), self.external_force)
    }

    /// The start time t_0 (the integrator grid and the sensor instants start there).
    #[inline]
    pub fn start_time(&self) -> f64 {
        self.start_time
    }

    /// Sets the state [p, p'] at time `t` (Model Exchange: the solver owns the state).
    #[inline]
    pub fn set_state(&mut self, t: f64, position: f64, velocity: f64) {
        self.x = Vector2::new(position, velocity);
        self.time = t;
    }

    /// Acceleration p'' at the current time and state with the held inputs (the same value
    /// as [`Plant::acceleration`] there).
    pub fn current_acceleration(&mut self) -> f64 {
        let f = self.forces();
        let base = self.base(&f, self.x[0]);
        f.accel(self.x[0], self.x[1], f.disturbance(self.time), &base)
    }

    /// [`Plant::current_acceleration`] by the polynomial of the co-simulation's steps
    /// ([`Forces::accel`]: its remainder below 1e-18 m/s^2, the two within a few units of
    /// the last place of the forces), for Model Exchange, which evaluates the
    /// same inputs at many nearby states: the forces are kept while the inputs and the
    /// disturbance are, and the ripple's base while the position is within
    /// `RIPPLE_OFFSET` of its phase (one sin_cos per about 60 um of travel at the default
    /// magnet pitch instead of one per evaluation).
    pub fn near_acceleration(&mut self) -> f64 {
        let key = [
            self.current.to_bits(),
            self.external_force.to_bits(),
            self.params.disturbance_amplitude.to_bits(),
            self.params.disturbance_frequency.to_bits(),
        ];
        let pos = self.x[0];
        let kept = matches!(&self.near.at, Some((k, f, base))
            if *k == key && (!f.ripple || (f.wavenumber * (pos - base.pos)).abs() <= RIPPLE_OFFSET));
        if !kept {
            self.renew_near(key, pos);
        }
        match &self.near.at {
            Some((_, f, base)) => f.accel(pos, self.x[1], f.disturbance(self.time), base),
            None => self.current_acceleration(),
        }
    }

    /// [`Plant::near_acceleration`]'s forces (for new inputs) and ripple base (at `pos`).
    #[inline(never)]
    fn renew_near(&mut self, key: NearKey, pos: f64) {
        let f = match self.near.at {
            Some((k, f, _)) if k == key => f,
            _ => self.forces(),
        };
        let base = self.base(&f, pos);
        self.near.at = Some((key, f, base));
    }

    /// [`Forces::base`] at `pos`, the phase's sin and cos remembered.
    fn base(&mut self, f: &Forces, pos: f64) -> Base {
        if !f.ripple {
            return f.base(pos);
        }
        let m = &mut self.phase;
        if !(m.valid && m.pos.to_bits() == pos.to_bits()) {
            let (s, c) = (f.wavenumber * pos).sin_cos();
            *m = PhaseMemo { valid: true, pos, sin: s, cos: c };
        }
        f.base_at_phase(pos, (m.sin, m.cos))
    }

    /// The partial derivatives of the acceleration `p'' = f(t, p, p', i, F_ext)` at the
    /// current time and state with the held inputs (see [`Partials`] for the equations).
    /// Exact: the derivatives of the written force, not of the evaluation's polynomial
    /// (which is within 1e-18 m/s^2 of it).
    pub fn acceleration_partials(&self) -> Partials {
        let p = &self.params;
        let (pos, vel) = (self.x[0], self.x[1]);
        let inv_m = 1.0 / p.mass;
        let slope = self.applied_current_slope();
        let i_sat = self.applied_current();
        let k = 2.0 * PI / p.magnet_pitch;
        let (mut d_pos, mut ripple) = (-p.cable_stiffness, 0.0);
        if p.cogging_force != 0.0 || p.ripple_factor != 0.0 {
            let phase = 2.0 * k * pos + 0.7;
            d_pos -= p.cogging_force * k * (k * pos).cos()
                + 2.0 * k * p.ripple_factor * p.force_constant * i_sat * phase.cos();
            ripple = p.ripple_factor * phase.sin();
        }
        let mut d_vel = -p.viscous_friction;
        let z = vel.abs() / p.coulomb_velocity;
        if p.coulomb_friction != 0.0 && z <= 20.0 {
            // d tanh z / dz = 1 - tanh^2 z = 4 e / (1 + e)^2, e = exp(-2 |z|); beyond
            // |z| = 20 the force is +-Fc exactly (see the evaluation), its slope 0.
            let e = (-2.0 * z).exp();
            d_vel -= p.coulomb_friction / p.coulomb_velocity * (4.0 * e / ((1.0 + e) * (1.0 + e)));
        }
        let omega = 2.0 * PI * p.disturbance_frequency;
        let d_time =
            if omega == 0.0 { 0.0 } else { p.disturbance_amplitude * omega * (omega * self.time).cos() };
        Partials {
            position: d_pos * inv_m,
            velocity: d_vel * inv_m,
            current: p.force_constant * (1.0 - ripple) * slope * inv_m,
            external_force: inv_m,
            time: d_time,
        }
    }

    /// `d i_sat / d i`: 1 inside the amplifier's range `|i| < i_max`, 0 from the corner
    /// `|i| = i_max` on (the one-sided derivative towards saturation: a larger command
    /// gives no more current).
    pub fn applied_current_slope(&self) -> f64 {
        if self.current.abs() < self.params.current_limit {
            1.0
        } else {
            0.0
        }
    }

    /// Acceleration p'' at time `t` and state `x` with the held inputs.
    pub fn acceleration(&self, t: f64, x: &Vector2<f64>) -> f64 {
        let f = self.forces();
        f.accel(x[0], x[1], f.disturbance(t), &f.base(x[0]))
    }

    /// Grid point `j` of the grid, `t_0 + j h_s`.
    fn grid_point(&self, j: f64) -> f64 {
        self.start_time + j * self.params.integrator_step
    }

    /// `t` on the grid: the grid point within [`INSTANT_TOLERANCE`] substeps of it, or `t`
    /// itself; with the index of the last grid point at or before it.
    fn on_grid(&self, t: f64) -> (f64, f64) {
        crate::grid::on_grid(t, self.start_time, self.params.integrator_step)
    }

    /// Integrates from the current time to `t_end` with the held input (see the module
    /// doc: DOPRI5 from the start to the end of the call, or RK4 substeps on the grid). A
    /// `t_end` within [`INSTANT_TOLERANCE`] grid steps of a grid point is that grid point,
    /// so the state at a grid point depends only on the grid points covered, not on how a
    /// master rounds time. Allocates nothing.
    pub fn advance_to(&mut self, t_end: f64) {
        let (t_end, _) = self.on_grid(t_end);
        let (t, j) = self.on_grid(self.time);
        if t < t_end {
            match self.params.integrator {
                Integrator::Rk4 => self.advance_rk4(t, j, t_end),
                Integrator::Dopri5 => self.advance_dopri5(t, t_end),
            }
        }
        self.time = t_end.max(self.time);
    }

    /// [`Plant::advance_to`], undone when the state becomes non-finite: then the plant keeps
    /// its time and state, and the result is false. Copies only what a step changes.
    pub fn advance_to_finite(&mut self, t_end: f64) -> bool {
        let saved = (self.x, self.time, self.step_hint, self.work, self.phases);
        self.advance_to(t_end);
        if self.x[0].is_finite() && self.x[1].is_finite() {
            return true;
        }
        (self.x, self.time, self.step_hint, self.work, self.phases) = saved;
        false
    }

    /// Fixed RK4 substeps on the grid `t_0 + j h_s` (j counted as an integer): full
    /// substeps between grid points, a shortened one from or to a point off the grid.
    fn advance_rk4(&mut self, mut t: f64, mut j: f64, t_end: f64) {
        let hs = self.params.integrator_step;
        let f = self.forces();
        let mut d = [0.0; 4];
        while t < t_end {
            let next = self.grid_point(j + 1.0);
            // A substep below the resolution of t (next == t at a large time) would never
            // advance: take the rest of the step as one substep.
            let (h, to) = if next <= t || next > t_end {
                (t_end - t, t_end)
            } else if t == self.grid_point(j) {
                (hs, next)
            } else {
                (next - t, next)
            };
            stage_disturbance(&f, &mut self.phases, t, h, &RK4_C, &mut d);
            let (p, v) = (self.x[0], self.x[1]);
            let b = f.base(p);
            let a1 = f.accel(p, v, d[0], &b);
            let (p2, v2) = (p + 0.5 * h * v, v + 0.5 * h * a1);
            let a2 = f.accel(p2, v2, d[1], &b);
            let (p3, v3) = (p + 0.5 * h * v2, v + 0.5 * h * a2);
            let a3 = f.accel(p3, v3, d[2], &b);
            let (p4, v4) = (p + h * v3, v + h * a3);
            let a4 = f.accel(p4, v4, d[3], &b);
            self.x = Vector2::new(
                p + (v + 2.0 * v2 + 2.0 * v3 + v4) * (h / 6.0),
                v + (a1 + 2.0 * a2 + 2.0 * a3 + a4) * (h / 6.0),
            );
            self.work.steps += 1;
            self.work.evaluations += 4;
            t = to;
            j += 1.0;
        }
    }

    /// Dormand-Prince 5(4) steps with error control from `t` to exactly `t_end`.
    fn advance_dopri5(&mut self, mut t: f64, t_end: f64) {
        use dopri5::{A2, A3, A4, A5, A6, B, C, E};
        // The error over the tolerance by a multiplication (no division on the step's path).
        let inv_tol = 1.0 / self.params.integrator_tolerance;
        let span = t_end - t;
        let h_min = (self.params.integrator_step * 1e-2).max(span * 1e-4);
        let f = self.forces();
        let mut h = if self.step_hint > 0.0 { self.step_hint.min(span) } else { span };
        let (mut p, mut v) = (self.x[0], self.x[1]);
        let mut d = [0.0; 7];
        // k_i = (v_i, a_i): the stage velocities and accelerations.
        let mut kv = [0.0; 7];
        let mut ka = [0.0; 7];
        kv[0] = v;
        let mut base = self.base(&f, p);
        ka[0] = f.accel(p, v, f.disturbance(t), &base);
        self.work.evaluations += 1;
        // The last accepted step within this call and its error (0: none yet); whether the
        // last trial was rejected.
        let (mut h_acc, mut err_acc, mut rejected) = (0.0, 0.0, false);
        loop {
            let rem = t_end - t;
            let trial = h;
            // Within 1 % of the end: stretch to it rather than leave a sliver.
            // A step below the resolution of t (t + h == t, or t + h == t_end though h is
            // shorter than the rest, at a large time) cannot be taken as proposed: the rest
            // is one step, accepted whatever its error.
            let stalled = t + h <= t || (t + h >= t_end && h * 1.01 < rem);
            let last = h * 1.01 >= rem || t + h >= t_end || stalled;
            if last {
                h = rem;
            }
            stage_disturbance(&f, &mut self.phases, t, h, &C, &mut d);
            macro_rules! stage {
                ($i:expr, $a:expr) => {{
                    // The last stage enters last: the sum of the others does not wait for it.
                    let n = $a.len() - 1;
                    let (mut sp, mut sv) = (0.0, 0.0);
                    for j in 0..n {
                        sp += $a[j] * kv[j];
                        sv += $a[j] * ka[j];
                    }
                    let hl = h * $a[n];
                    let (ps, vs) = ((p + h * sp) + hl * kv[n], (v + h * sv) + hl * ka[n]);
                    kv[$i] = vs;
                    ka[$i] = f.accel(ps, vs, d[$i], &base);
                    (ps, vs)
                }};
            }
            stage!(1, A2);
            stage!(2, A3);
            stage!(3, A4);
            stage!(4, A5);
            stage!(5, A6);
            let (p5, v5) = stage!(6, B);
            self.work.evaluations += 6;
            let (mut ep, mut ev) = (0.0, 0.0);
            for j in 0..7 {
                ep += E[j] * kv[j];
                ev += E[j] * ka[j];
            }
            let err = (h * ep).abs().max((h * ev).abs()) * inv_tol;
            // A NaN error is accepted: the caller sees the non-finite state.
            // (`trial`: a minimal step stretched by up to 1 % to land is still minimal.)
            if !(err > 1.0) || h.min(trial) <= h_min || stalled {
                // Below err = (0.9 / 5)^5 the factor is 5.
                let mut fac = if err > 1.8896e-4 { 0.9 * inv_fifth_root(err) } else { 5.0 };
                if h_acc > 0.0 && err > 0.0 {
                    // Gustafsson's predictive control: the errors grow towards a velocity
                    // reversal, so the trend of the last two steps bounds the factor.
                    let trend = (h / h_acc) * inv_fifth_root(err / err_acc);
                    fac = fac.min((fac * trend).max(0.2));
                }
                if rejected {
                    // No growth right after a rejection.
                    fac = fac.min(1.0);
                    rejected = false;
                }
                let proposal = (h * fac).max(h_min);
                self.work.steps += 1;
                p = p5;
                v = v5;
                if last {
                    // A step cut to land on t_end says little about the next one.
                    self.step_hint = proposal.max(trial);
                    break;
                }
                h_acc = h;
                err_acc = err.max(1e-2);
                t += h;
                h = proposal;
                if f.ripple && (f.wavenumber * (p - base.pos)).abs() > REBASE_OFFSET {
                    base = f.base(p);
                }
                // FSAL: the last stage is the next step's first (the input is held).
                kv[0] = kv[6];
                ka[0] = ka[6];
            } else {
                self.work.rejected += 1;
                rejected = true;
                h = (h * (0.9 * inv_fifth_root(err)).max(0.2)).max(h_min);
            }
        }
        self.x = Vector2::new(p, v);
    }

    /// Index of the sensor sample that a reading at time `t` belongs to.
    pub fn sensor_index(&self, t: f64) -> u64 {
        let k = (t / self.params.sensor_period + INSTANT_TOLERANCE).floor();
        if k <= 0.0 {
            0
        } else {
            k as u64
        }
    }

    /// Gaussian noise of sensor sample `k`: a function of (noise_seed, k) only.
    pub fn noise(&self, k: u64) -> f64 {
        if self.params.sensor_noise == 0.0 {
            return 0.0;
        }
        let n: f64 = SampleRng::new(self.params.noise_seed, k).sample(StandardNormal);
        self.params.sensor_noise * n
    }

    /// Sensor reading y = quantize(p + n_k, q) at the current time.
    pub fn measured_position(&self) -> f64 {
        self.reading(self.time)
    }

    /// The reading of the sensor sample at `instant` (its noise `n_k`, k =
    /// [`Plant::sensor_index`] of the instant) from the current position.
    pub fn reading(&self, instant: f64) -> f64 {
        let y = self.x[0] + self.noise(self.sensor_index(instant));
        let q = self.params.sensor_resolution;
        if q > 0.0 {
            // `+ 0.0` turns a rounded -0.0 into 0.0.
            (y / q).round() * q + 0.0
        } else {
            y
        }
    }
}

/// SplitMix64's increment (the golden ratio) and finaliser.
const GOLDEN: u64 = 0x9e37_79b9_7f4a_7c15;

fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The random stream of one sensor sample: SplitMix64 from a hash of (seed, k). For one
/// seed the start states of distinct k are distinct (the finaliser is a bijection).
struct SampleRng(u64);

impl SampleRng {
    fn new(seed: u64, k: u64) -> Self {
        SampleRng(mix64(mix64(seed ^ 0x5851_f42d_4c95_7f2d).wrapping_add(k.wrapping_mul(GOLDEN))))
    }
}

impl RngCore for SampleRng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(GOLDEN);
        mix64(self.0)
    }

    fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }

    fn fill_bytes(&mut self, dst: &mut [u8]) {
        rand::rand_core::impls::fill_bytes_via_next(self, dst)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Closed-form response of M p'' = Ke i - Kv p' to a constant current from rest:
    /// v(t) = (Ke i / Kv)(1 - e^{-a t}), p(t) = (Ke i / Kv)(t - (1 - e^{-a t}) / a), a = Kv/M.
    fn linear_solution(p: &PlantParams, i: f64, t: f64) -> (f64, f64) {
        let a = p.viscous_friction / p.mass;
        let vinf = p.force_constant * i / p.viscous_friction;
        (vinf * (t - (-(a * t)).exp_m1() * -1.0 / a), vinf * -(-(a * t)).exp_m1())
    }

    #[test]
    fn linear_part_matches_the_closed_form() {
        for integrator in [Integrator::Dopri5, Integrator::Rk4] {
            let params = PlantParams { integrator, ..PlantParams::linear() };
            let mut plant = Plant::new(params, 0.0).unwrap();
            plant.set_inputs(0.7, 0.0);
            let mut worst: f64 = 0.0;
            for k in 1..=2000 {
                let t = f64::from(k) * 1e-3;
                plant.advance_to(t);
                let (p, v) = linear_solution(&params, 0.7, t);
                worst = worst.max((plant.position() - p).abs() / p.abs().max(1e-12));
                assert!((plant.velocity() - v).abs() <= 1e-12 * v.abs().max(1.0));
                assert_eq!(plant.measured_position(), plant.position());
            }
            assert!(worst < 1e-10, "{integrator:?}: relative position error {worst}");
        }
    }

    #[test]
    fn variable_steps_reach_the_point_exactly_and_agree() {
        for integrator in [Integrator::Dopri5, Integrator::Rk4] {
            let mut a = Plant::new(PlantParams { integrator, ..Default::default() }, 0.0).unwrap();
            let mut b = a.clone();
            a.set_inputs(1.0, 0.0);
            b.set_inputs(1.0, 0.0);
            a.advance_to(0.01);
            for t in [0.00025, 0.0033, 0.007, 0.01] {
                b.advance_to(t);
                assert_eq!(b.time(), t);
            }
            assert!((a.position() - b.position()).abs() < 1e-12, "{integrator:?}");
        }
    }

    /// One DOPRI5 step per 1 ms away from the velocity reversals; the friction's tanh
    /// refines the steps around a reversal (the start from rest is one).
    #[test]
    fn dopri5_takes_one_step_per_millisecond_when_smooth_and_refines_at_a_reversal() {
        let mut plant = Plant::new(PlantParams::default(), 0.0).unwrap();
        let run = |plant: &mut Plant, current: f64, from: u32| {
            plant.set_inputs(current, 0.0);
            let before = plant.work().steps;
            for k in from + 1..=from + 100 {
                plant.advance_to(f64::from(k) * 1e-3);
            }
            plant.work().steps - before
        };
        // About the scan's speed (0.03 m/s) and acceleration (0.5 m/s^2).
        let start = run(&mut plant, 0.2, 0);
        let smooth = run(&mut plant, 0.2, 100);
        assert!(plant.velocity() > 0.03);
        let reversal = run(&mut plant, -0.5, 200);
        assert!(plant.velocity() < 0.0);
        assert_eq!(smooth, 100, "{:?}", plant.work());
        // Measured: 118 and 134 steps.
        assert!(start > 105 && reversal > 105, "no refinement: {start}, {reversal}");
        assert!(start < 150 && reversal < 150, "{start}, {reversal}");
    }

    /// The acceleration output (its phase shared with the next call) is the acceleration
    /// at the plant's state, bit for bit, before and after a step.
    #[test]
    fn the_acceleration_output_is_the_acceleration_at_the_state() {
        let p = PlantParams { disturbance_amplitude: 0.03, ..Default::default() };
        let mut plant = Plant::new(p, 0.0).unwrap();
        for k in 1..=300 {
            plant.set_inputs(if k % 7 < 3 { 0.4 } else { -0.3 }, 0.0);
            let x = Vector2::new(plant.position(), plant.velocity());
            assert_eq!(plant.current_acceleration(), plant.acceleration(plant.time(), &x));
            plant.advance_to(f64::from(k) * 1e-3);
            let x = Vector2::new(plant.position(), plant.velocity());
            assert_eq!(plant.current_acceleration(), plant.acceleration(plant.time(), &x), "k = {k}");
        }
    }

    #[test]
    fn dopri5_coefficients_are_consistent() {
        use dopri5::*;
        let rows: [&[f64]; 6] = [&A2, &A3, &A4, &A5, &A6, &B];
        for (i, row) in rows.iter().enumerate() {
            assert!((row.iter().sum::<f64>() - C[i + 1]).abs() < 1e-15, "row {i}");
        }
        assert!((B.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        assert!(E.iter().sum::<f64>().abs() < 1e-15);
        // Order conditions of the 5th-order weights up to sum b_i c_i^4 = 1/5.
        for q in 1..=4 {
            let s: f64 = B.iter().zip(C).map(|(b, c)| b * c.powi(q)).sum();
            assert!((s - 1.0 / f64::from(q + 1)).abs() < 1e-15, "q = {q}");
        }
    }

    #[test]
    fn inv_fifth_root_is_accurate_over_the_range_of_errors() {
        let mut x: f64 = 1.8e-4;
        while x < 1e300 {
            for m in [1.0, 1.1, 1.37, 1.5, 1.81, 1.99] {
                let y = x * m;
                let want = y.powf(-0.2);
                assert!((inv_fifth_root(y) - want).abs() <= 2e-2 * want, "x = {y:e}");
            }
            x *= 2.0;
        }
        assert_eq!(inv_fifth_root(f64::INFINITY), 0.0);
        assert!((inv_fifth_root(32.0) - 0.5).abs() < 1e-2);
    }

    /// The ripple's polynomial about a base against sin itself, at offsets up to the bound.
    #[test]
    fn the_ripple_polynomial_is_the_ripple_near_its_base() {
        let p = PlantParams {
            viscous_friction: 0.0,
            coulomb_friction: 0.0,
            cable_force: 0.0,
            cable_stiffness: 0.0,
            ..Default::default()
        };
        let f = Forces::new(&p, 2.5, 0.0);
        let k = 2.0 * PI / p.magnet_pitch;
        let mut rng = SampleRng::new(3, 4);
        let mut worst: f64 = 0.0;
        for _ in 0..20000 {
            let u = |r: &mut SampleRng| (r.next_u64() >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            let x0 = u(&mut rng) * 0.2;
            let x = x0 + 2.0 * u(&mut rng) * RIPPLE_OFFSET / k;
            let base = f.base(x0);
            let written = f.drive
                - (p.cogging_force * (k * x).sin()
                    + p.ripple_factor * p.force_constant * 2.5 * (2.0 * k * x + 0.7).sin())
                    / p.mass;
            worst = worst.max((f.accel(x, 0.0, 0.0, &base) - written).abs());
        }
        assert!(worst < 2e-15, "{worst:e}");
    }

    /// Model Exchange's acceleration against the exact one along a scan-like path, the
    /// inputs and the disturbance changing on the way (each change makes new forces).
    #[test]
    fn the_near_acceleration_is_the_acceleration() {
        let params =
            PlantParams { disturbance_amplitude: 0.3, disturbance_frequency: 37.0, ..Default::default() };
        let mut plant = Plant::new(params, 0.0).unwrap();
        let mut rng = SampleRng::new(5, 6);
        let (mut worst, mut scale): (f64, f64) = (0.0, 0.0);
        let mut pos = 0.0;
        for k in 0..20000 {
            let u = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            pos += u * 2e-5;
            if k % 97 == 0 {
                plant.set_inputs(u * 8.0, u);
            }
            if k % 1000 == 0 {
                plant.set_disturbance(0.3 + u, 37.0);
            }
            plant.set_state(k as f64 * 1e-5, pos, u * 0.3);
            let exact = plant.current_acceleration();
            worst = worst.max((plant.near_acceleration() - exact).abs());
            scale = scale.max(exact.abs());
        }
        assert!(worst <= 8.0 * f64::EPSILON * scale, "{worst:e} at |a| up to {scale}");
    }

    #[test]
    fn noise_depends_on_seed_and_index_only() {
        let plant = Plant::new(PlantParams::default(), 0.0).unwrap();
        let other = Plant::new(PlantParams { noise_seed: 2, ..Default::default() }, 0.0).unwrap();
        assert_eq!(plant.noise(5), plant.noise(5));
        assert_ne!(plant.noise(5), plant.noise(6));
        assert_ne!(plant.noise(5), other.noise(5));
        let n = 200_000;
        let a: Vec<f64> = (0..n).map(|k| plant.noise(k) / 1e-9).collect();
        let b: Vec<f64> = (0..n).map(|k| other.noise(k) / 1e-9).collect();
        let nf = n as f64;
        let mean = a.iter().sum::<f64>() / nf;
        let var = a.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / nf;
        // 5 sigma bounds: sd(mean) = 1/sqrt(n), sd(var) = sqrt(2/n), sd(correlation) = 1/sqrt(n).
        let bound = 5.0 / nf.sqrt();
        assert!(mean.abs() < bound && (var - 1.0).abs() < 5.0 * (2.0 / nf).sqrt(), "mean {mean} var {var}");
        let lag1 = a.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / nf;
        let lag7 = a.iter().zip(&a[7..]).map(|(x, y)| x * y).sum::<f64>() / nf;
        let seeds = a.iter().zip(&b).map(|(x, y)| x * y).sum::<f64>() / nf;
        assert!(lag1.abs() < bound && lag7.abs() < bound, "correlation across k: {lag1}, {lag7}");
        assert!(seeds.abs() < bound, "correlation across seeds: {seeds}");
        // The tails of N(0, 1): P(|n| > 2) = 0.0455, P(|n| > 3) = 0.0027.
        let p2 = a.iter().filter(|x| x.abs() > 2.0).count() as f64 / nf;
        let p3 = a.iter().filter(|x| x.abs() > 3.0).count() as f64 / nf;
        assert!((p2 - 0.0455).abs() < 0.003 && (p3 - 0.0027).abs() < 0.0006, "tails {p2} {p3}");
        assert_eq!(plant.sensor_index(0.003), 3);
        assert_eq!(plant.sensor_index(0.0029999), 2);
    }

    #[test]
    fn saturation_ripple_and_disturbance() {
        let mut plant = Plant::new(PlantParams::default(), 0.0).unwrap();
        plant.set_inputs(10.0, 0.0);
        assert_eq!(plant.applied_current(), 3.0);
        let x = Vector2::new(0.0, 0.0);
        let p = PlantParams::default();
        let expected = (p.force_constant * 3.0
            - p.ripple_factor * p.force_constant * 3.0 * 0.7f64.sin()
            - p.cable_force)
            / p.mass;
        assert!((plant.acceleration(0.0, &x) - expected).abs() < 1e-12);
        plant.set_disturbance(0.03, 1.0);
        assert!((plant.acceleration(0.25, &x) - expected - 0.03).abs() < 1e-12);
        assert_eq!(Plant::new(PlantParams { mass: 0.0, ..p }, 0.0).unwrap_err().name, "mass");
    }

    /// Every nonlinear term at a position and velocity where its value is known by hand
    /// (default parameters, i = 2 A, tau = 24 mm, Ke = 33.2554 N/A, M = 10 kg):
    ///
    /// * p = tau/4 = 6 mm, v = 0.1 m/s: cogging 0.5 sin(pi/2) = 0.5 N; ripple
    ///   0.02 Ke 2 sin(pi + 0.7) = -0.8569487 N; cable 1 + 50 x 0.006 = 1.3 N; viscous
    ///   14.196 x 0.1 = 1.4196 N; Coulomb 0.2 tanh(1000) = 0.2 N:
    ///   (66.5108 - 1.4196 - 0.2 - 0.5 + 0.8569487 - 1.3) / 10 = 6.394814868 m/s^2;
    /// * p = -6 mm, v = -0.05 mm/s (inside the Coulomb smoothing, tanh(-0.5) = -0.4621172):
    ///   cogging -0.5 N, ripple 0.02 Ke 2 sin(-pi + 0.7) = -0.8569487 N, cable 0.7 N, viscous
    ///   -7.098e-4 N, Coulomb -0.0924234 N: 6.726088191 m/s^2.
    #[test]
    fn nonlinear_terms_at_hand_computed_states() {
        let mut plant = Plant::new(PlantParams::default(), 0.0).unwrap();
        plant.set_inputs(2.0, 0.0);
        for (pos, vel, want) in [(0.006, 0.1, 6.394814867504657), (-0.006, -5e-5, 6.726088190649857)] {
            let a = plant.acceleration(0.0, &Vector2::new(pos, vel));
            assert!((a - want).abs() < 1e-12, "p = {pos}, v = {vel}: {a} vs {want}");
        }
    }

    /// The partial derivatives against central differences of the acceleration, at random
    /// states across several magnet pitches, velocities through the Coulomb smoothing and
    /// beyond, currents on both sides of zero below the limit and times of the disturbance.
    /// The step h_j = 1e-6 x (the scale of the variable) leaves a truncation error of
    /// f''' h^2 / 6 and a rounding error of 1e-16 |f| / h: below 1e-6 relative to the
    /// largest partial of the same row.
    #[test]
    fn the_partials_are_the_central_differences_of_the_acceleration() {
        let p = PlantParams { disturbance_amplitude: 0.03, disturbance_frequency: 1.3, ..Default::default() };
        let mut rng = SampleRng::new(5, 7);
        let u = |r: &mut SampleRng| (r.next_u64() >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
        for n in 0..2000 {
            let mut plant = Plant::new(p, 0.0).unwrap();
            let pos = 0.1 * u(&mut rng);
            // Inside the Coulomb smoothing (|v| ~ v_c), across it, and far beyond.
            let vel = [1e-4, 1e-3, 0.1][n % 3] * 2.0 * u(&mut rng);
            let (i, f_ext, t) = (5.0 * u(&mut rng), 2.0 * u(&mut rng), 10.0 * u(&mut rng));
            if (i.abs() - p.current_limit).abs() < 1e-3 {
                continue;
            }
            plant.set_inputs(i, f_ext);
            plant.set_state(t, pos, vel);
            let d = plant.acceleration_partials();
            let at = |t: f64, pos: f64, vel: f64, i: f64, f_ext: f64| {
                let mut q = Plant::new(p, 0.0).unwrap();
                q.set_inputs(i, f_ext);
                q.acceleration(t, &Vector2::new(pos, vel))
            };
            let hp = 1e-6 * p.magnet_pitch;
            let hv = 1e-6 * p.coulomb_velocity.max(vel.abs());
            let (hi, hf, ht) = (1e-6, 1e-6, 1e-6);
            let fd = [
                (at(t, pos + hp, vel, i, f_ext) - at(t, pos - hp, vel, i, f_ext)) / (2.0 * hp),
                (at(t, pos, vel + hv, i, f_ext) - at(t, pos, vel - hv, i, f_ext)) / (2.0 * hv),
                (at(t, pos, vel, i + hi, f_ext) - at(t, pos, vel, i - hi, f_ext)) / (2.0 * hi),
                (at(t, pos, vel, i, f_ext + hf) - at(t, pos, vel, i, f_ext - hf)) / (2.0 * hf),
                (at(t + ht, pos, vel, i, f_ext) - at(t - ht, pos, vel, i, f_ext)) / (2.0 * ht),
            ];
            let exact = [d.position, d.velocity, d.current, d.external_force, d.time];
            let scale = exact.iter().chain(&fd).fold(0.0f64, |m, x| m.max(x.abs()));
            for (j, (e, f)) in exact.iter().zip(&fd).enumerate() {
                assert!(
                    (e - f).abs() <= 1e-6 * scale,
                    "partial {j} at p = {pos}, v = {vel}, i = {i}: {e} vs {f}"
                );
            }
            if i.abs() > p.current_limit {
                assert_eq!(d.current, 0.0);
                assert_eq!(plant.applied_current_slope(), 0.0);
            }
        }
    }

    /// The shared trigonometry against the equations written out, at random states.
    #[test]
    fn the_shared_trigonometry_is_the_written_force() {
        let p = PlantParams { disturbance_amplitude: 0.03, disturbance_frequency: 1.3, ..Default::default() };
        let mut plant = Plant::new(p, 0.0).unwrap();
        plant.set_inputs(1.7, 0.4);
        let mut rng = SampleRng::new(9, 9);
        for _ in 0..1000 {
            let u = |r: &mut SampleRng| (r.next_u64() >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            let (pos, vel, t) = (u(&mut rng), 1e-3 * u(&mut rng), 10.0 * u(&mut rng));
            let k = 2.0 * PI / p.magnet_pitch;
            let i = 1.7;
            let written = (p.force_constant * i
                - p.viscous_friction * vel
                - p.coulomb_friction * (vel / p.coulomb_velocity).tanh()
                - p.cogging_force * (k * pos).sin()
                - p.ripple_factor * p.force_constant * i * (2.0 * k * pos + 0.7).sin()
                - p.cable_force
                - p.cable_stiffness * pos
                + 0.4)
                / p.mass
                + p.disturbance_amplitude * (2.0 * PI * p.disturbance_frequency * t).sin();
            let a = plant.acceleration(t, &Vector2::new(pos, vel));
            assert!((a - written).abs() < 1e-14, "{a} vs {written}");
        }
    }
}
