//! Grunwald-Letnikov fractional integral with a compressed memory (`docs/model.md` §5).
//!
//! # What is computed
//!
//! The fractional integral of order `beta` in (0, 1) of a sampled signal `g_0, g_1, ...`
//! (sample period `T`, lower limit 0), in Grunwald-Letnikov form:
//!
//! ```text
//! I_n = T^beta sum_{j=0..n} w_j g_{n-j},   w_0 = 1,  w_j = w_{j-1} (1 - (1 - beta)/j)
//!     (w_j = Gamma(j + beta) / (Gamma(beta) Gamma(j + 1)) ~ j^(beta-1) / Gamma(beta))
//! ```
//!
//! The controllers use `beta = 1 - eta`: `D^(eta-1) g = I_n` and
//! `D^eta g = (I_n - I_{n-1}) / T` (with `I_{-1} = 0`). The backward difference of the GL
//! integral of order `1 - eta` *is* the GL derivative of order `eta`, since
//! `(1 - q)(1 - q)^(-beta) = (1 - q)^eta` for the shift operator `q`, so the sliding variable
//! and the equivalent control stay consistent.
//!
//! [`FullGl`] evaluates the sum with its full memory: O(n) work per sample and a history that
//! grows without bound. It is kept as the test oracle.
//!
//! [`FractionalIntegral`] is what the controllers run: **kernel compression**. The newest
//! `L0 + 1` samples (lags `j = 0..=L0`, `L0 = head`, default 16) use the exact weights; every
//! older lag uses `w_j ~ sum_k c_k lambda_k^j`, a sum of `K` decaying exponentials obtained
//! from the exact integral representation
//!
//! ```text
//! w_j = (sin(pi beta)/pi) int_0^inf e^(-j s) e^(-beta s) (1 - e^(-s))^(-beta) ds
//! ```
//!
//! discretised with the trapezoid rule in `u = ln s` on the grid `u_k = k h` (`h` = `step`):
//!
//! ```text
//! s_k = e^(u_k),  lambda_k = e^(-s_k),
//! c_k = h (sin(pi beta)/pi) s_k e^(-beta s_k) (1 - e^(-s_k))^(-beta)     (all c_k > 0)
//! ```
//!
//! The grid is cut on both sides for the design horizon `N` (default 1e7 samples) and the
//! truncation `tolerance` (default 1e-8, relative to `w_j`):
//!
//! * above: nodes whose contribution at the first compressed lag `L0 + 1` is below
//!   `tolerance/10` of `w_{L0+1}` are dropped (they decay doubly exponentially);
//! * below: the infinitely many nodes with `N s_k << 1` are **merged into one mode** with the
//!   same zeroth and first moments (`c = sum c_m`, `s = sum c_m s_m / sum c_m`). Its error is
//!   of second order, `~ (j s_cut)^(3 - beta)` relative, instead of the `(j s_cut)^(1 - beta)`
//!   of plain truncation, so `K` stays small for any `beta` (plain truncation would need
//!   ~110 nodes at `beta = 1/2` and ~400 at `beta = 0.9` for the same tolerance, against 47
//!   and 48). The cut is the highest one whose merge error at `j = N` is below `tolerance`
//!   (the relative merge error grows with `j`, so `j = N` is the worst lag; the tests check
//!   every lag).
//!
//! All `lambda_k` are in (0, 1) and all `c_k > 0`, so every mode is stable and the
//! approximate kernel stays positive. Each mode is one state updated in O(1) per sample,
//!
//! ```text
//! y_k <- lambda_k y_k + c_k lambda_k^(L0+1) g_{n-L0-1}
//! I_n  = T^beta ( sum_{j=0..L0} w_j g_{n-j} + sum_k y_k )
//! ```
//!
//! where `lambda_k y_k` is evaluated as `y_k - mu_k y_k` with `mu_k = 1 - lambda_k =
//! -expm1(-s_k)` (`lambda_k` itself rounds to 1 for the slowest modes, `mu_k` keeps full
//! precision), and `lambda_k^m = exp(m ln1p(-mu_k))`.
//!
//! # Error and cost (measured by the tests of this module)
//!
//! Default design: `L0 = 16`, `h = 0.5`, `N = 1e7`, `tolerance = 1e-8`. For `beta = 1/2` it
//! has `K = 47` modes (45 to 48 for `beta` in [0.1, 0.9]).
//!
//! * Weights: the largest relative error `|w~_j - w_j| / w_j` over every lag
//!   `L0 < j <= 1e7` is 8.8e-9 for `beta = 1/2` (3.6e-8 at `beta = 0.1`, 6.1e-9 at 0.9,
//!   at most 5e-8 over `beta` in [0.01, 0.99]). The trapezoid error is about
//!   `2 |Gamma(1 - beta + 2 pi i/h)| / Gamma(1 - beta) ~ exp(-pi^2/h)`, larger for small
//!   `beta`; it is why the default step is 0.5 rather than 0.7, which gives 2.1e-6 (with
//!   34 modes). Past the horizon the merged mode slowly forgets the oldest memory: 2.3e-8
//!   at 2e7 samples, 9e-7 at 1e8.
//! * Time domain, against [`FullGl`] over 1e6 samples (`beta = 1/2`, T = 1 ms), the
//!   error relative to `T^beta sum_j w_j |g_{n-j}|` is at most 4.3e-10 for a constant,
//!   1.2e-10 for a ramp and 8.6e-10 for `sig^(1/2)` of a sinusoidal error trace (2.0e-9
//!   relative to `max |I|`): test `compressed_matches_full_gl_over_a_million_samples`.
//! * Cost per sample: `L0 + 1` multiply-adds for the head and 7 flops per mode, about 370
//!   flops (~60 ns); the state is `2 (L0 + 1) + 3 K` numbers and a few scalars (1475 bytes
//!   of postcard),
//!   fixed at construction. All buffers are allocated in [`FractionalIntegral::new`];
//!   [`FractionalIntegral::push`] allocates nothing (test `tests/control_no_alloc.rs`).

use super::{require_open, require_positive, ParamError};
#[cfg(not(feature = "std"))]
use crate::math::Float;
use alloc::{format, string::String, vec, vec::Vec};
use core::f64::consts::{LN_2, PI};
use serde::{Deserialize, Serialize};

/// Exact Grunwald-Letnikov weights `w_0..w_{count-1}` of the integral of order `beta`:
/// `w_0 = 1`, `w_j = w_{j-1} (1 - (1 - beta)/j)`.
pub fn gl_weights(beta: f64, count: usize) -> Vec<f64> {
    let mut w = Vec::with_capacity(count);
    let mut last = 1.0;
    for j in 0..count {
        if j > 0 {
            last *= 1.0 - (1.0 - beta) / j as f64;
        }
        w.push(last);
    }
    w
}

fn validate_order(beta: f64, sample_period: f64) -> Result<(), ParamError> {
    require_open("beta", beta, 0.0, 1.0)?;
    require_positive("sample_period", sample_period)
}

/// Full-memory Grunwald-Letnikov integral: the test and benchmark oracle.
///
/// O(n) work per sample and O(n) memory (the history and the weights grow with every
/// [`FullGl::push`], which therefore allocates). Not for use inside a controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FullGl {
    beta: f64,
    scale: f64,
    weights: Vec<f64>,
    history: Vec<f64>,
    value: f64,
}

impl FullGl {
    /// An empty integral of order `beta` in (0, 1) for the sample period `sample_period`.
    pub fn new(beta: f64, sample_period: f64) -> Result<Self, ParamError> {
        validate_order(beta, sample_period)?;
        Ok(FullGl {
            beta,
            scale: sample_period.powf(beta),
            weights: vec![1.0],
            history: Vec::new(),
            value: 0.0,
        })
    }

    /// Appends `g_n` and returns `I_n = T^beta sum_{j=0..n} w_j g_{n-j}`.
    pub fn push(&mut self, g: f64) -> f64 {
        self.history.push(g);
        let n = self.history.len() - 1;
        while self.weights.len() <= n {
            let j = self.weights.len();
            let next = self.weights[j - 1] * (1.0 - (1.0 - self.beta) / j as f64);
            self.weights.push(next);
        }
        let sum: f64 = self.weights.iter().zip(self.history.iter().rev()).map(|(w, g)| w * g).sum();
        self.value = self.scale * sum;
        self.value
    }

    /// `I_n` of the last sample pushed (0 before the first).
    pub fn value(&self) -> f64 {
        self.value
    }

    /// Number of samples pushed.
    pub fn len(&self) -> usize {
        self.history.len()
    }

    /// True before the first sample.
    pub fn is_empty(&self) -> bool {
        self.history.is_empty()
    }

    /// Forgets the history.
    pub fn reset(&mut self) {
        self.history.clear();
        self.value = 0.0;
    }
}

/// Design of the compressed kernel (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GlDesign {
    /// `L0`: lags `0..=L0` use the exact weights (default 16).
    pub head: usize,
    /// Trapezoid step `h` in `u = ln s` (default 0.5); the weight error is about `exp(-pi^2/h)`.
    pub step: f64,
    /// Number of samples `N` the kernel is designed for (default 1e7: 2.8 h at 1 kHz).
    pub horizon: u64,
    /// Relative weight error allowed for each truncation of the `u` grid (default 1e-8).
    pub tolerance: f64,
}

impl Default for GlDesign {
    fn default() -> Self {
        GlDesign { head: 16, step: 0.5, horizon: 10_000_000, tolerance: 1e-8 }
    }
}

impl GlDesign {
    /// `1 <= head <= 1024`, `0 < step <= 1.5`, `head + 2 <= horizon <= 1e15`,
    /// `1e-14 <= tolerance <= 1e-2`.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(1..=1024).contains(&self.head) {
            return Err(ParamError {
                name: "fractional_head",
                value: self.head as f64,
                expected: "an integer in [1, 1024]".into(),
            });
        }
        if !(self.step.is_finite() && self.step > 0.0 && self.step <= 1.5) {
            return Err(ParamError {
                name: "fractional_step",
                value: self.step,
                expected: "in (0, 1.5]".into(),
            });
        }
        let min_horizon = self.head as u64 + 2;
        if !(min_horizon..=1_000_000_000_000_000).contains(&self.horizon) {
            return Err(ParamError {
                name: "fractional_horizon",
                value: self.horizon as f64,
                expected: format!("an integer in [{min_horizon}, 1e15] (head + 2 at least)"),
            });
        }
        if !(self.tolerance.is_finite() && (1e-14..=1e-2).contains(&self.tolerance)) {
            return Err(ParamError {
                name: "fractional_tolerance",
                value: self.tolerance,
                expected: "in [1e-14, 1e-2]".into(),
            });
        }
        Ok(())
    }
}

/// `ln(1 - e^(-s))` for `s > 0`, accurate for small and large `s`.
fn ln_one_minus_exp_neg(s: f64) -> f64 {
    if s < LN_2 {
        (-(-s).exp_m1()).ln()
    } else {
        (-(-s).exp()).ln_1p()
    }
}

/// One exponential mode `c e^(-j s)` of the kernel, kept as `(c, s)`.
#[derive(Debug, Clone, Copy)]
struct Mode {
    c: f64,
    s: f64,
}

/// The trapezoid nodes of the integral representation for one `beta` and step `h`.
struct Nodes {
    beta: f64,
    h: f64,
    ln_front: f64,
}

impl Nodes {
    fn new(beta: f64, h: f64) -> Self {
        Nodes { beta, h, ln_front: h.ln() + ((PI * beta).sin() / PI).ln() }
    }

    /// The node at `u = k h`: `ln c = ln_front + (1 - beta) u - beta s - beta ln((1 - e^(-s))/s)`,
    /// written so that it stays finite when `s = e^u` underflows.
    fn at(&self, k: i64) -> Mode {
        let u = k as f64 * self.h;
        let s = u.exp();
        let ln_ratio = if s < 1e-4 { s * (s / 24.0 - 0.5) } else { ln_one_minus_exp_neg(s) - u };
        let ln_c = self.ln_front + (1.0 - self.beta) * u - self.beta * s - self.beta * ln_ratio;
        Mode { c: ln_c.exp(), s }
    }

    /// The nodes below `k_cut` merged into one mode (zeroth and first moments), and the
    /// error of that merge at lag `j`, `sum_m c_m e^(-j s_m) - c e^(-j s)`.
    fn merged_below(&self, k_cut: i64, j: f64) -> (Mode, f64) {
        let (mut m0, mut m1, mut exact) = (0.0, 0.0, 0.0);
        let mut k = k_cut - 1;
        // The merged weights fall like e^(-(1-beta) h m); stop when they no longer count.
        while k_cut - k < 1_000_000 {
            let node = self.at(k);
            m0 += node.c;
            m1 += node.c * node.s;
            exact += node.c * (-j * node.s).exp();
            if node.c < 1e-18 * m0 {
                break;
            }
            k -= 1;
        }
        let merged = Mode { c: m0, s: m1 / m0 };
        (merged, exact - merged.c * (-j * merged.s).exp())
    }
}

/// Designs the modes approximating `w_j` for `head < j <= horizon`.
fn design_modes(beta: f64, d: &GlDesign) -> Result<Vec<Mode>, ParamError> {
    let nodes = Nodes::new(beta, d.step);
    let first_lag = (d.head + 1) as f64;
    let w_first = gl_weights(beta, d.head + 2)[d.head + 1];
    let horizon = d.horizon as f64;
    let too_many = || ParamError {
        name: "fractional_tolerance",
        value: d.tolerance,
        expected: "a design with at most 4000 modes; raise the tolerance or the step".into(),
    };

    // Upper cut: from the node nearest s = 1 upwards while a node still counts at lag L0+1.
    let mut k_top = 0i64;
    loop {
        let node = nodes.at(k_top + 1);
        if node.s > 1.0 / first_lag && node.c * (-first_lag * node.s).exp() < 0.1 * d.tolerance * w_first {
            break;
        }
        k_top += 1;
        if k_top > 4000 {
            return Err(too_many());
        }
    }

    // Lower cut: start where N s ~ 1 and move down until the merge error at j = N is small.
    let mut k_cut = ((-horizon.ln()) / d.step).floor() as i64;
    let merged = loop {
        if k_top - k_cut > 4000 {
            return Err(too_many());
        }
        let (merged, err) = nodes.merged_below(k_cut, horizon);
        let w_n: f64 =
            (k_cut..=k_top).map(|k| nodes.at(k)).map(|m| m.c * (-horizon * m.s).exp()).sum::<f64>()
                + merged.c * (-horizon * merged.s).exp();
        if err.abs() <= d.tolerance * w_n {
            break merged;
        }
        k_cut -= 1;
    };
    let mut modes = vec![merged];
    modes.extend((k_cut..=k_top).map(|k| nodes.at(k)));
    Ok(modes)
}

/// Compressed-memory Grunwald-Letnikov integral of order `beta` (see the module
/// documentation for the method, its error and its cost).
///
/// ```
/// use wafer_core::control::fractional::FractionalIntegral;
/// let mut i = FractionalIntegral::new(0.5, 1e-3).unwrap();
/// let mut last = 0.0;
/// for _ in 0..=1000 {
///     last = i.push(1.0);
/// }
/// // The half integral of 1 at t = 1 s is 2 sqrt(1/pi) = 1.128379; GL is first-order accurate.
/// assert!((last - 1.128379).abs() < 1e-3);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawIntegral")]
pub struct FractionalIntegral {
    beta: f64,
    sample_period: f64,
    design: GlDesign,
    /// `T^beta`.
    scale: f64,
    /// Exact weights `w_0..=w_L0`.
    head_weights: Vec<f64>,
    /// The newest `L0 + 1` samples; `ring[pos]` is the oldest, the next to leave.
    ring: Vec<f64>,
    pos: usize,
    /// `mu_k = 1 - lambda_k` of every mode.
    decay: Vec<f64>,
    /// `c_k lambda_k^(L0+1)`: how much of a sample leaving the head enters mode k.
    inject: Vec<f64>,
    /// Sum of `inject` (= the compressed weight of lag L0+1).
    inject_sum: f64,
    /// Mode states `y_k`.
    tail: Vec<f64>,
    /// `sum_k lambda_k y_k`: the tail of the next sample before its injection.
    tail_next: f64,
    /// `I_n` of the last sample pushed.
    value: f64,
}

/// The serialized form, checked by `TryFrom` so that a corrupt state cannot break the
/// buffer invariants.
#[derive(Deserialize)]
struct RawIntegral {
    beta: f64,
    sample_period: f64,
    design: GlDesign,
    scale: f64,
    head_weights: Vec<f64>,
    ring: Vec<f64>,
    pos: usize,
    decay: Vec<f64>,
    inject: Vec<f64>,
    inject_sum: f64,
    tail: Vec<f64>,
    tail_next: f64,
    value: f64,
}

impl TryFrom<RawIntegral> for FractionalIntegral {
    type Error = String;

    fn try_from(r: RawIntegral) -> Result<Self, String> {
        let len = r.design.head + 1;
        let k = r.decay.len();
        if r.head_weights.len() != len || r.ring.len() != len || r.pos >= len {
            return Err(format!(
                "fractional integral: expected {len} head weights and samples and pos < {len}, found {}, {} and {}",
                r.head_weights.len(),
                r.ring.len(),
                r.pos
            ));
        }
        if k == 0 || r.inject.len() != k || r.tail.len() != k {
            return Err(format!(
                "fractional integral: expected as many injections and states as modes ({k} > 0), found {} and {}",
                r.inject.len(),
                r.tail.len()
            ));
        }
        Ok(FractionalIntegral {
            beta: r.beta,
            sample_period: r.sample_period,
            design: r.design,
            scale: r.scale,
            head_weights: r.head_weights,
            ring: r.ring,
            pos: r.pos,
            decay: r.decay,
            inject: r.inject,
            inject_sum: r.inject_sum,
            tail: r.tail,
            tail_next: r.tail_next,
            value: r.value,
        })
    }
}

impl FractionalIntegral {
    /// Whether `other` has the same order, period and compressed kernel, bit for bit (a
    /// restored state's operator against the one its parameters give).
    pub fn same_design(&self, other: &Self) -> bool {
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        self.beta.to_bits() == other.beta.to_bits()
            && self.sample_period.to_bits() == other.sample_period.to_bits()
            && self.design == other.design
            && self.scale.to_bits() == other.scale.to_bits()
            && bits(&self.head_weights) == bits(&other.head_weights)
            && bits(&self.decay) == bits(&other.decay)
            && bits(&self.inject) == bits(&other.inject)
            && self.inject_sum.to_bits() == other.inject_sum.to_bits()
    }

    /// Whether every sample and mode state is finite.
    pub fn state_is_finite(&self) -> bool {
        self.ring.iter().chain(&self.tail).chain([&self.tail_next, &self.value]).all(|x| x.is_finite())
    }

    /// The integral of order `beta` in (0, 1) with the default [`GlDesign`].
    pub fn new(beta: f64, sample_period: f64) -> Result<Self, ParamError> {
        Self::with_design(beta, sample_period, GlDesign::default())
    }

    /// The integral of order `beta` in (0, 1) with an explicit design.
    pub fn with_design(beta: f64, sample_period: f64, design: GlDesign) -> Result<Self, ParamError> {
        validate_order(beta, sample_period)?;
        design.validate()?;
        let modes = design_modes(beta, &design)?;
        let len = design.head + 1;
        let first_lag = len as f64;
        let decay: Vec<f64> = modes.iter().map(|m| -(-m.s).exp_m1()).collect();
        let inject: Vec<f64> = modes.iter().map(|m| m.c * (-first_lag * m.s).exp()).collect();
        Ok(FractionalIntegral {
            beta,
            sample_period,
            design,
            scale: sample_period.powf(beta),
            head_weights: gl_weights(beta, len),
            ring: vec![0.0; len],
            pos: 0,
            inject_sum: inject.iter().sum(),
            tail: vec![0.0; modes.len()],
            decay,
            inject,
            tail_next: 0.0,
            value: 0.0,
        })
    }

    /// `I_n` if `g` were pushed now, without changing the state: equal, bit for bit, to what
    /// [`FractionalIntegral::push`] would return.
    pub fn preview(&self, g: f64) -> f64 {
        let newer = self.ring[..self.pos].iter().rev();
        let older = self.ring[self.pos + 1..].iter().rev();
        let head: f64 = self.head_weights[1..]
            .iter()
            .zip(newer.chain(older))
            .fold(self.head_weights[0] * g, |acc, (w, x)| acc + w * x);
        let leaving = self.ring[self.pos];
        self.scale * (head + (self.tail_next + self.inject_sum * leaving))
    }

    /// Adds the sample `g_n` and returns `I_n`. O(L0 + K), allocates nothing.
    pub fn push(&mut self, g: f64) -> f64 {
        let value = self.preview(g);
        self.push_previewed(g, value);
        value
    }

    /// [`FractionalIntegral::push`] of `g` when `value` is what [`FractionalIntegral::preview`]
    /// returned for `g` in this state: the head's sum is not formed a second time. Leaves
    /// the state that `push(g)` leaves, bit for bit.
    pub fn push_previewed(&mut self, g: f64, value: f64) {
        debug_assert_eq!(value.to_bits(), self.preview(g).to_bits());
        let leaving = self.ring[self.pos];
        self.ring[self.pos] = g;
        self.pos = (self.pos + 1) % self.ring.len();
        // The modes advance independently (one loop the compiler vectorises), then their
        // decayed values are summed in order (the same sum as one fused loop).
        for ((y, mu), inj) in self.tail.iter_mut().zip(&self.decay).zip(&self.inject) {
            *y = (*y - *mu * *y) + *inj * leaving;
        }
        let mut next = 0.0;
        for (y, mu) in self.tail.iter().zip(&self.decay) {
            next += *y - *mu * *y;
        }
        self.tail_next = next;
        self.value = value;
    }

    /// `I_n` of the last sample pushed (0 before the first).
    pub fn value(&self) -> f64 {
        self.value
    }

    /// Forgets the history (the design is kept).
    pub fn reset(&mut self) {
        self.ring.iter_mut().for_each(|x| *x = 0.0);
        self.tail.iter_mut().for_each(|x| *x = 0.0);
        self.pos = 0;
        self.tail_next = 0.0;
        self.value = 0.0;
    }

    /// The order `beta`.
    pub fn beta(&self) -> f64 {
        self.beta
    }

    /// The sample period `T` \[s\].
    pub fn sample_period(&self) -> f64 {
        self.sample_period
    }

    /// The design the kernel was built with.
    pub fn design(&self) -> &GlDesign {
        &self.design
    }

    /// Number `K` of exponential modes.
    pub fn modes(&self) -> usize {
        self.decay.len()
    }

    /// The weight the operator applies to lag `j` (exact for `j <= L0`, the sum of
    /// exponentials beyond).
    pub fn weight(&self, j: u64) -> f64 {
        let first = self.head_weights.len() as u64;
        if j < first {
            return self.head_weights[j as usize];
        }
        let m = (j - first) as f64;
        self.decay.iter().zip(&self.inject).map(|(mu, inj)| inj * (m * (-mu).ln_1p()).exp()).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::PI;

    /// Lanczos approximation (g = 7, n = 9) of ln Gamma(x) for x > 0.5, ~1e-15 relative.
    fn ln_gamma(x: f64) -> f64 {
        const G: f64 = 7.0;
        const C: [f64; 9] = [
            0.999_999_999_999_809_9,
            676.520_368_121_885_1,
            -1_259.139_216_722_402_8,
            771.323_428_777_653_1,
            -176.615_029_162_140_6,
            12.507_343_278_686_905,
            -0.138_571_095_265_720_12,
            9.984_369_578_019_572e-6,
            1.505_632_735_149_311_6e-7,
        ];
        assert!(x > 0.5);
        let x = x - 1.0;
        let mut a = C[0];
        for (i, c) in C.iter().enumerate().skip(1) {
            a += c / (x + i as f64);
        }
        let t = x + G + 0.5;
        0.5 * (2.0 * PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
    }

    fn gamma(x: f64) -> f64 {
        ln_gamma(x).exp()
    }

    #[test]
    fn ln_gamma_is_right() {
        assert!((gamma(1.5) - PI.sqrt() / 2.0).abs() < 1e-14);
        assert!((gamma(2.5) - 0.75 * PI.sqrt()).abs() < 1e-14);
        assert!((ln_gamma(11.0) - 3_628_800f64.ln()).abs() < 1e-13);
    }

    /// Drives `f` with `g(t_n)`, n = 0..=steps, and returns the final value.
    fn run(f: &mut impl FnMut(f64) -> f64, steps: usize, h: f64, g: impl Fn(f64) -> f64) -> f64 {
        let mut last = 0.0;
        for n in 0..=steps {
            last = f(g(n as f64 * h));
        }
        last
    }

    /// The four analytic cases of `docs/model.md` §5.5 at h = 1e-3, t = 1, with GL's
    /// first-order error c h / t: the compressed operator reproduces the GL error constants.
    #[test]
    fn analytic_cases_with_first_order_error() {
        let h = 1e-3;
        let n = 1000;
        let g32 = gamma(1.5);
        let g52 = gamma(2.5);
        // I^(1/2)[1] and I^(1/2)[t]
        let mut op = FractionalIntegral::new(0.5, h).unwrap();
        let i1 = run(&mut |g| op.push(g), n, h, |_| 1.0);
        let exact1 = 1.0 / g32;
        assert!(((i1 - exact1) - 4.23e-4).abs() < 0.01e-4, "I[1] error {}", i1 - exact1);
        assert!(((i1 - exact1) / exact1 - 0.375 * h).abs() < 0.01 * 0.375 * h);
        op.reset();
        let it = run(&mut |g| op.push(g), n, h, |t| t);
        let exact_t = 1.0 / g52;
        assert!(((it - exact_t) - 2.82e-4).abs() < 0.01e-4, "I[t] error {}", it - exact_t);
        assert!(((it - exact_t) / exact_t - 0.375 * h).abs() < 0.02 * 0.375 * h);
        // D^(1/2)[t] and D^(1/2)[t^2] as backward differences of I^(1/2) / h.
        for (g, exact, c, abs) in [
            (&(|t: f64| t) as &dyn Fn(f64) -> f64, 1.0 / g32, -0.125, Some(-1.41e-4)),
            (&|t: f64| t * t, 2.0 / g52, -0.375, None),
        ] {
            op.reset();
            let mut prev = 0.0;
            let mut d = 0.0;
            for k in 0..=n {
                let now = op.push(g(k as f64 * h));
                d = (now - prev) / h;
                prev = now;
            }
            let rel = (d - exact) / exact;
            assert!((rel - c * h).abs() < 0.03 * c.abs() * h, "D: relative error {rel}, expected {}", c * h);
            if let Some(abs) = abs {
                assert!(((d - exact) - abs).abs() < 0.01e-4, "D[t] error {}", d - exact);
            }
        }
        // The error is first order: halving h halves it.
        let mut fine = FractionalIntegral::new(0.5, h / 2.0).unwrap();
        let i_fine = run(&mut |g| fine.push(g), 2 * n, h / 2.0, |_| 1.0);
        let ratio = (i1 - exact1) / (i_fine - exact1);
        assert!((ratio - 2.0).abs() < 0.01, "error ratio {ratio}");
    }

    /// GL of a constant c is c h^beta Gamma(n+1+beta) / (Gamma(1+beta) n!) exactly.
    #[test]
    fn constant_input_identity() {
        let n_max = if cfg!(debug_assertions) { 20_000 } else { 300_000 };
        for beta in [0.1, 0.5, 0.9] {
            let (h, c): (f64, f64) = (1e-3, 2.5);
            let mut full = FullGl::new(beta, h).unwrap();
            let mut op = FractionalIntegral::new(beta, h).unwrap();
            // Gamma(n+1+beta)/(Gamma(1+beta) n!) by the product recursion, and the partial sum
            // of the exact weights (full GL of a constant, without its O(n^2) cost).
            let (mut ratio, mut weight, mut weight_sum) = (1.0, 1.0, 0.0);
            for n in 0..=n_max {
                if n > 0 {
                    ratio *= (n as f64 + beta) / n as f64;
                    weight *= 1.0 - (1.0 - beta) / n as f64;
                }
                weight_sum += weight;
                let exact = c * h.powf(beta) * ratio;
                let vc = op.push(c);
                // Both recursions round at every step: allow n eps.
                let tol = 4e-16 * (n + 16) as f64;
                assert!((c * h.powf(beta) * weight_sum / exact - 1.0).abs() < tol, "sum of w_j at n {n}");
                if n <= 16 {
                    // The head is exact.
                    assert!((vc - exact).abs() <= 1e-14 * exact, "beta {beta} n {n}: {vc} vs {exact}");
                }
                if n <= 2000 {
                    let vf = full.push(c);
                    assert!((vf / exact - 1.0).abs() < 1e-13, "full GL at n {n}: {vf} vs {exact}");
                }
                if n % 997 == 0 || n == n_max {
                    let lg =
                        ln_gamma(n as f64 + 1.0 + beta) - ln_gamma(1.0 + beta) - ln_gamma(n as f64 + 1.0);
                    let by_gamma = c * h.powf(beta) * lg.exp();
                    // ln-gamma cancels ~eps ln Gamma(n) of its digits.
                    let tol = 1e-15 * ln_gamma(n as f64 + 1.0).max(1.0) + 1e-13;
                    assert!((by_gamma / exact - 1.0).abs() < tol, "ln-gamma vs product at n {n}");
                    assert!((vc / exact - 1.0).abs() < 1e-8, "compressed at n {n}: {vc} vs {exact}");
                }
            }
        }
    }

    /// The largest relative weight error over every lag `L0 < j <= n_max`, by recursion
    /// (`p_k <- lambda_k p_k`), and over a log-spaced set of lags by direct evaluation.
    fn max_weight_error(op: &FractionalIntegral, n_max: u64) -> f64 {
        let beta = op.beta();
        let first = op.head_weights.len() as u64;
        let lambda: Vec<f64> = op.decay.iter().map(|mu| 1.0 - mu).collect();
        let mut p = op.inject.clone();
        let mut w = op.head_weights[first as usize - 1];
        let mut worst: f64 = 0.0;
        for j in first..=n_max {
            w *= 1.0 - (1.0 - beta) / j as f64;
            // Eight partial sums, so that the loop vectorises.
            let mut partial = [0.0; 8];
            for (pc, lc) in p.chunks_mut(8).zip(lambda.chunks(8)) {
                for ((s, p), l) in partial.iter_mut().zip(pc.iter_mut()).zip(lc) {
                    *s += *p;
                    *p *= l;
                }
            }
            let approx: f64 = partial.iter().sum();
            worst = worst.max((approx - w).abs() / w);
        }
        worst
    }

    #[test]
    fn head_weights_are_exact_and_the_tail_is_positive() {
        for beta in [0.05, 0.3, 0.5, 0.7, 0.95] {
            let op = FractionalIntegral::new(beta, 1e-3).unwrap();
            let exact = gl_weights(beta, 17);
            for (j, w) in exact.iter().enumerate() {
                assert_eq!(op.weight(j as u64), *w);
            }
            assert!(op.inject.iter().all(|c| *c > 0.0));
            assert!(op.decay.iter().all(|mu| *mu > 0.0 && *mu < 1.0));
            assert!(op.modes() < 80, "beta {beta}: {} modes", op.modes());
        }
    }

    /// The largest relative weight error at every lag up to 2000 and then at lags 0.3 %
    /// apart up to `n_max`, against the exact recursion.
    fn weight_error_at_log_spaced_lags(op: &FractionalIntegral, n_max: u64) -> f64 {
        let beta = op.beta();
        let (mut worst, mut w, mut next) = (0.0f64, 1.0, 17u64);
        for j in 1..=n_max {
            w *= 1.0 - (1.0 - beta) / j as f64;
            if j == next {
                worst = worst.max((op.weight(j) / w - 1.0).abs());
                next = if j < 2000 { j + 1 } else { (j as f64 * 1.003) as u64 };
            }
        }
        worst
    }

    #[test]
    fn weights_match_at_log_spaced_lags_for_many_orders() {
        // Measured with the default design: 5e-8 (beta 0.01, the trapezoid error grows as beta
        // falls), 8.8e-9 (beta 0.5), 3.8e-9 (beta 0.99).
        for (beta, bound) in [
            (0.01, 8e-8),
            (0.05, 8e-8),
            (0.3, 4e-8),
            (0.5, 1.5e-8),
            (0.7, 1.5e-8),
            (0.95, 1.5e-8),
            (0.99, 1.5e-8),
        ] {
            let op = FractionalIntegral::new(beta, 1e-3).unwrap();
            let err = weight_error_at_log_spaced_lags(&op, 10_000_000);
            assert!(err < bound, "beta {beta}: weight error {err}");
            // The design error is not hidden by rounding: it is far above 1e-12.
            assert!(err > 1e-10, "beta {beta}: weight error {err}");
        }
    }

    #[test]
    #[cfg_attr(debug_assertions, ignore = "1e7 lags x 50 modes: run with --release")]
    fn weight_error_over_every_lag_to_the_horizon() {
        // The paper's order; the log-spaced test covers the others.
        let op = FractionalIntegral::new(0.5, 1e-3).unwrap();
        let err = max_weight_error(&op, 10_000_000);
        println!("beta 0.5, K = {}: max relative weight error over 16 < j <= 1e7: {err:.3e}", op.modes());
        assert!(err < 1.5e-8, "max weight error {err}");
    }

    #[test]
    fn weights_with_the_spec_step() {
        // Step 0.7: ~2e-6, as the trapezoid estimate says.
        let design = GlDesign { step: 0.7, ..GlDesign::default() };
        let op = FractionalIntegral::with_design(0.5, 1e-3, design).unwrap();
        let err = max_weight_error(&op, 100_000);
        assert!(err > 1e-7 && err < 3e-6, "step 0.7: {err}");
    }

    #[test]
    fn weights_beyond_the_horizon() {
        let op = FractionalIntegral::new(0.5, 1e-3).unwrap();
        let mut j = 1e7f64;
        while j <= 1e8 {
            let exact = (ln_gamma(j + 0.5) - ln_gamma(1.5) - ln_gamma(j + 1.0)).exp() * 0.5;
            let err = (op.weight(j as u64) / exact - 1.0).abs();
            assert!(err < 1e-6, "lag {j}: {err}");
            j *= 1.1;
        }
    }

    /// Compares the compressed operator, driven through every sample, with full GL evaluated
    /// at checkpoints only (O(n) each). Returns the largest error relative to
    /// `T^beta sum_j w_j |g_{n-j}|` and relative to `max |I|`.
    fn compare_with_full_gl(beta: f64, samples: usize, g: impl Fn(usize) -> f64) -> (f64, f64) {
        let h: f64 = 1e-3;
        let signal: Vec<f64> = (0..samples).map(g).collect();
        let weights = gl_weights(beta, samples);
        let scale = h.powf(beta);
        let mut op = FractionalIntegral::new(beta, h).unwrap();
        let checkpoints: Vec<usize> = (0..samples)
            .filter(|n| *n < 100 || n % 7919 == 0 || *n == samples - 1 || n.is_power_of_two())
            .collect();
        let mut next = 0;
        let (mut worst_abs_sum, mut worst_peak, mut peak) = (0.0f64, 0.0f64, 0.0f64);
        let mut errors = Vec::new();
        for (n, x) in signal.iter().enumerate() {
            let v = op.push(*x);
            if next < checkpoints.len() && checkpoints[next] == n {
                next += 1;
                let (mut sum, mut abs_sum) = (0.0, 0.0);
                for (w, x) in weights[..=n].iter().zip(signal[..=n].iter().rev()) {
                    sum += w * x;
                    abs_sum += w * x.abs();
                }
                let (exact, abs_sum) = (scale * sum, scale * abs_sum);
                peak = peak.max(exact.abs());
                if abs_sum > 0.0 {
                    worst_abs_sum = worst_abs_sum.max((v - exact).abs() / abs_sum);
                }
                errors.push((v - exact).abs());
            }
        }
        for e in errors {
            worst_peak = worst_peak.max(e / peak);
        }
        (worst_abs_sum, worst_peak)
    }

    /// sig^(1/2) of a recorded-like error trace: a sinusoidal error of a few um with a slow
    /// drift and a second harmonic, in millimetres as the controllers use it.
    fn recorded_like(n: usize) -> f64 {
        let t = n as f64 * 1e-3;
        let e = 2e-3 * (2.0 * PI * 0.37 * t).sin() + 0.7e-3 * (2.0 * PI * 5.3 * t + 0.4).sin() + 1e-4;
        e.signum() * e.abs().sqrt()
    }

    #[test]
    fn compressed_matches_full_gl_on_short_runs() {
        for beta in [0.2, 0.5, 0.8] {
            for (name, g) in [
                ("constant", &(|_| 1.0) as &dyn Fn(usize) -> f64),
                ("ramp", &|n| n as f64 * 1e-3),
                ("sig", &recorded_like),
            ] {
                let (rel, rel_peak) = compare_with_full_gl(beta, 50_000, g);
                assert!(rel < 2e-8 && rel_peak < 2e-8, "beta {beta} {name}: {rel} {rel_peak}");
            }
        }
    }

    #[test]
    #[cfg_attr(debug_assertions, ignore = "1e6 samples with full-GL checkpoints: run with --release")]
    fn compressed_matches_full_gl_over_a_million_samples() {
        let mut report = Vec::new();
        for (name, g) in [
            ("constant", &(|_| 1.0) as &dyn Fn(usize) -> f64),
            ("ramp", &|n| n as f64 * 1e-3),
            ("sig^(1/2)(e)", &recorded_like),
        ] {
            let (rel, rel_peak) = compare_with_full_gl(0.5, 1_000_000, g);
            report.push((name, rel, rel_peak));
            assert!(rel < 1e-6 && rel_peak < 1e-6, "{name}: {rel} {rel_peak}");
            // Much better than the acceptance bound: the design gives ~1e-8.
            assert!(rel < 3e-8, "{name}: {rel}");
        }
        println!("(signal, max |error| / sum |terms|, max |error| / max |I|): {report:?}");
    }

    #[test]
    fn preview_equals_push_and_reset_restarts() {
        let mut op = FractionalIntegral::new(0.5, 1e-3).unwrap();
        let fresh = op.clone();
        let mut twin = op.clone();
        for n in 0..500 {
            let g = recorded_like(n * 13);
            let p = op.preview(g);
            assert_eq!(p.to_bits(), op.push(g).to_bits());
            assert_eq!(op.value(), p);
            // push_previewed leaves the state push leaves, bit for bit.
            twin.push_previewed(g, twin.preview(g));
            assert_eq!(twin.tail_next.to_bits(), op.tail_next.to_bits(), "sample {n}");
            assert_eq!(twin, op);
        }
        op.reset();
        assert_eq!(op, fresh);
    }

    #[test]
    fn state_size_is_fixed_and_serde_round_trips() {
        let mut op = FractionalIntegral::new(0.5, 1e-3).unwrap();
        for n in 0..10 {
            op.push(recorded_like(n));
        }
        let a = postcard::to_allocvec(&op).unwrap();
        for n in 10..10_000 {
            op.push(recorded_like(n));
        }
        let b = postcard::to_allocvec(&op).unwrap();
        assert_eq!(a.len(), b.len());
        let mut back: FractionalIntegral = postcard::from_bytes(&b).unwrap();
        assert_eq!(back, op);
        for n in 10_000..10_100 {
            assert_eq!(back.push(recorded_like(n)).to_bits(), op.push(recorded_like(n)).to_bits());
        }
        // A state whose buffers do not match its design is rejected, not accepted.
        let mut broken = op.clone();
        broken.ring.pop();
        let bytes = postcard::to_allocvec(&broken).unwrap();
        assert!(postcard::from_bytes::<FractionalIntegral>(&bytes).is_err());
    }

    #[test]
    fn rejects_bad_orders_and_designs() {
        for beta in [0.0, 1.0, -0.5, f64::NAN] {
            assert_eq!(FractionalIntegral::new(beta, 1e-3).unwrap_err().name, "beta");
            assert_eq!(FullGl::new(beta, 1e-3).unwrap_err().name, "beta");
        }
        assert_eq!(FractionalIntegral::new(0.5, 0.0).unwrap_err().name, "sample_period");
        let d = GlDesign::default();
        for (bad, name) in [
            (GlDesign { head: 0, ..d }, "fractional_head"),
            (GlDesign { step: 0.0, ..d }, "fractional_step"),
            (GlDesign { step: f64::NAN, ..d }, "fractional_step"),
            (GlDesign { horizon: 17, ..d }, "fractional_horizon"),
            (GlDesign { tolerance: 0.5, ..d }, "fractional_tolerance"),
        ] {
            assert_eq!(FractionalIntegral::with_design(0.5, 1e-3, bad).unwrap_err().name, name);
        }
    }

    #[test]
    fn full_gl_oracle_basics() {
        let mut f = FullGl::new(0.5, 1e-3).unwrap();
        assert!(f.is_empty());
        f.push(1.0);
        f.push(1.0);
        // w_0 + w_1 = 1 + 0.5
        assert!((f.value() - 1e-3f64.sqrt() * 1.5).abs() < 1e-15);
        assert_eq!(f.len(), 2);
        f.reset();
        assert_eq!(f.value(), 0.0);
        assert!(f.is_empty());
    }
}
