//! The loop in the frequency domain: the sampled-data PID loop as a discrete-time transfer
//! function, its margins, and the report that `wafer-fmu analyze` writes ([`report`]).
//!
//! The controller samples the measured position at k T and its command takes effect at
//! (k + 1) T, held until (k + 2) T (`docs/model.md` §4.1). From the sampled error to the
//! sampled position the loop is therefore exactly the discrete-time transfer function
//!
//! ```text
//! L(z) = z^-1 C(z) P_d(z)
//! C(z)   = Kp ((c + w_i) z + (w_i - c)) / (c (z - 1))
//!             ((1 + c/w_d) z + (1 - c/w_d)) / ((1 + c/w_t) z + (1 - c/w_t)),   c = 2/T
//! P_d(z) = (g1 z + (phi12 g2 - e g1)) / ((z - 1)(z - e))                         (ZOH)
//!          e = exp(A T), phi12 = (e - 1)/A, g1 = B (e - 1 - A T)/A^2, g2 = B (e - 1)/A
//! ```
//!
//! `C(z)` is the PID's Tustin discretisation as implemented (`wafer_core::control::pid`),
//! `P_d(z)` the zero-order-hold equivalent of the nominal model `P(s) = B/(s (s - A))`
//! (`docs/model.md` §1.2), `z^-1` the computational delay. On the unit circle
//! `z = exp(j w T)`, 0 < w < pi/T:
//!
//! - gain crossovers: |L| = 1; phase margin `PM = (arg L mod 360 deg) - 180 deg`;
//! - phase crossovers: L real and negative; gain margin `GM = 1/|L|` (a GM below 1 at a low
//!   frequency is a gain-reduction margin of a conditionally stable loop);
//! - stability margin `sm = min |1 + L|`, the sensitivity peak `Ms = 1/sm`;
//! - closed-loop bandwidth: the first w where |L/(1 + L)| falls to 1/sqrt(2).
//!
//! The reported margins follow python-control's `stability_margins`: the GM whose
//! |log GM| is smallest, the PM smallest in magnitude. Every crossing is located by a scan
//! of a logarithmic grid and refined by bisection to the last bits, so the figures agree
//! with python-control's polynomial method to about 1e-12.
//!
//! The sliding-mode laws (SMC, FOSTA, ANN-FSA) switch, saturate and adapt: they have no
//! transfer function, and the report on the nominal model says so instead of inventing
//! margins for them. The report on a plant of the user's ([`plant`]) gives the one honest
//! linear view there is: SMC inside its boundary layer ([`smc_controller`]); FOSTA and
//! ANN-FSA have none (see [`plant::NO_LINEAR_VIEW`]).

pub mod linear;
pub mod measure;
pub mod plant;
pub mod plant_report;
pub mod report;

use num_complex::Complex64;
use std::f64::consts::PI;
use wafer_core::control::pid::PidParams;
use wafer_core::control::smc::SmcParams;

/// A rational function of z with real coefficients in descending powers, sampled at `dt`.
#[derive(Debug, Clone, PartialEq)]
pub struct Tf {
    pub num: Vec<f64>,
    pub den: Vec<f64>,
    pub dt: f64,
}

fn horner(c: &[f64], z: Complex64) -> Complex64 {
    c.iter().fold(Complex64::new(0.0, 0.0), |acc, &k| acc * z + k)
}

fn poly_mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

impl Tf {
    /// The value at `z`.
    pub fn eval(&self, z: Complex64) -> Complex64 {
        horner(&self.num, z) / horner(&self.den, z)
    }

    /// The frequency response at `w` [rad/s]: the value at z = exp(j w dt).
    pub fn at(&self, w: f64) -> Complex64 {
        self.eval(Complex64::from_polar(1.0, w * self.dt))
    }

    /// The series connection `self * other` (same sample period).
    pub fn then(&self, other: &Tf) -> Tf {
        Tf { num: poly_mul(&self.num, &other.num), den: poly_mul(&self.den, &other.den), dt: self.dt }
    }

    /// The first `n` samples of the impulse response (the difference equation of num/den).
    pub fn impulse(&self, n: usize) -> Vec<f64> {
        let (d, m) = (self.den.len(), self.num.len());
        let a0 = self.den[0];
        // Align num and den: y_k a0 = sum b_i x_{k-i-(d-m)} - sum_{i>=1} a_i y_{k-i}.
        let lag = d - m;
        let mut y = vec![0.0; n];
        for k in 0..n {
            let mut acc = 0.0;
            for (i, b) in self.num.iter().enumerate() {
                if k == i + lag {
                    acc += b;
                }
            }
            for (i, a) in self.den.iter().enumerate().skip(1) {
                if k >= i {
                    acc -= a * y[k - i];
                }
            }
            y[k] = acc / a0;
        }
        y
    }
}

/// `C(z)` of the PID with parameters `p` (its Tustin discretisation, gain Kp included).
pub fn pid_controller(p: &PidParams) -> Tf {
    let t = p.common.sample_period;
    let c = 2.0 / t;
    let (_, wi, wd, wt) = p.corners();
    let pi_num = [(c + wi) * p.kp(), (wi - c) * p.kp()];
    let pi_den = [c, -c];
    let lead_num = [1.0 + c / wd, 1.0 - c / wd];
    let lead_den = [1.0 + c / wt, 1.0 - c / wt];
    Tf { num: poly_mul(&pi_num, &lead_num), den: poly_mul(&pi_den, &lead_den), dt: t }
}

/// `P_d(z)`: the zero-order-hold equivalent of `P(s) = b/(s (s - a))` at sample period `t`
/// (a != 0).
pub fn zoh_nominal_plant(a: f64, b: f64, t: f64) -> Tf {
    // exp_m1 keeps the small differences e - 1 and e - 1 - a T accurate.
    let x = a * t;
    let em1 = x.exp_m1();
    let e = 1.0 + em1;
    let phi12 = em1 / a;
    let g1 = b * (em1 - x) / (a * a);
    let g2 = b * em1 / a;
    Tf { num: vec![g1, phi12 * g2 - e * g1], den: poly_mul(&[1.0, -1.0], &[1.0, -e]), dt: t }
}

/// The loop `L(z) = z^-1 C(z) P_d(z)` of the PID on its nominal model.
pub fn pid_loop(p: &PidParams) -> (Tf, Tf, Tf) {
    let c = pid_controller(p);
    let plant = zoh_nominal_plant(p.common.a_nominal, p.common.b_nominal, p.common.sample_period);
    let delay = Tf { num: vec![1.0], den: vec![1.0, 0.0], dt: p.common.sample_period };
    let l = delay.then(&c).then(&plant);
    (c, plant, l)
}

/// The controller's real start value `name`: from `overrides`, else from its description.
fn controller_real(
    overrides: &std::collections::BTreeMap<String, crate::description::Start>,
    name: &str,
) -> Result<f64, String> {
    use crate::description::{ModelMeta, Start};
    let meta =
        ModelMeta::by_identifier("WaferStageController").ok_or("WaferStageController is not registered")?;
    let value = overrides
        .get(name)
        .copied()
        .or_else(|| meta.by_name(name).and_then(|v| v.start))
        .ok_or_else(|| format!("WaferStageController has no start value for {name}"))?;
    match value {
        Start::Real(x) => Ok(x),
        Start::Integer(i) => Ok(f64::from(i)),
        Start::Boolean(b) => Err(format!("{name} = {b}; expected a number")),
    }
}

fn common_params_of(
    overrides: &std::collections::BTreeMap<String, crate::description::Start>,
) -> Result<wafer_core::control::CommonParams, String> {
    let real = |name: &str| controller_real(overrides, name);
    Ok(wafer_core::control::CommonParams {
        sample_period: real("sample_period")?,
        a_nominal: real("A_nominal")?,
        b_nominal: real("B_nominal")?,
        current_limit: real("current_limit")?,
    })
}

/// The PID parameters of the controller with start values `overrides` (the rest from its
/// description), checked as the controller checks them.
pub fn pid_params_of(
    overrides: &std::collections::BTreeMap<String, crate::description::Start>,
) -> Result<PidParams, String> {
    use crate::description::{ModelMeta, Start};
    let meta =
        ModelMeta::by_identifier("WaferStageController").ok_or("WaferStageController is not registered")?;
    let feedforward = overrides
        .get("pid_feedforward")
        .copied()
        .or_else(|| meta.by_name("pid_feedforward").and_then(|v| v.start))
        .ok_or("WaferStageController has no start value for pid_feedforward")?;
    let p = PidParams {
        common: common_params_of(overrides)?,
        crossover_frequency: controller_real(overrides, "pid_crossover_frequency")?,
        feedforward: matches!(feedforward, Start::Boolean(true)),
    };
    p.validate().map_err(|e| e.to_string())?;
    if p.common.a_nominal == 0.0 {
        return Err("A_nominal = 0: the analysis needs A_nominal != 0 (a pure double integrator)".into());
    }
    Ok(p)
}

/// The SMC parameters of the controller with start values `overrides`, checked.
pub fn smc_params_of(
    overrides: &std::collections::BTreeMap<String, crate::description::Start>,
) -> Result<SmcParams, String> {
    let real = |name: &str| controller_real(overrides, name);
    let p = SmcParams {
        common: common_params_of(overrides)?,
        lambda: real("smc_lambda")?,
        gain: real("smc_gain")?,
        boundary_layer: real("smc_boundary_layer")?,
    };
    p.validate().map_err(|e| e.to_string())?;
    Ok(p)
}

/// SMC inside its boundary layer (|s| < phi, the current unsaturated) as a linear
/// controller from the measured position to the current, u = -C(z) y at r = 0:
///
/// ```text
/// e = y,  e' = v = (1 - z^-1) e / T,  s = e' + lambda e
/// u = -(lambda + A_bar) e'/B_bar - (K/(B_bar phi)) s
///   = -[k_p + k_d (z - 1)/(T z)] y,  k_p = K lambda/(B_bar phi),  k_d = (lambda + A_bar + K/phi)/B_bar
/// ```
///
/// `None` when phi = 0 (the sign function: no linear region).
pub fn smc_controller(p: &SmcParams) -> Option<Tf> {
    let phi = p.boundary_layer;
    if phi <= 0.0 {
        return None;
    }
    let (t, a, b) = (p.common.sample_period, p.common.a_nominal, p.common.b_nominal);
    let kp = p.gain * p.lambda / (b * phi);
    let kd = (p.lambda + a + p.gain / phi) / b;
    Some(Tf { num: vec![kp + kd / t, -kd / t], den: vec![1.0, 0.0], dt: t })
}

/// Every crossing of one kind: frequency [rad/s] and the value there.
#[derive(Debug, Clone, PartialEq)]
pub struct Crossing {
    pub w: f64,
    pub value: f64,
}

/// The margins of a loop, with every crossing found.
#[derive(Debug, Clone, PartialEq)]
pub struct Margins {
    /// Gain crossovers (|L| = 1): frequency and phase margin [deg].
    pub gain_crossovers: Vec<Crossing>,
    /// Phase crossovers (L real, negative): frequency and gain margin 1/|L|.
    pub phase_crossovers: Vec<Crossing>,
    /// Local minima of |1 + L|: frequency and distance.
    pub stability: Vec<Crossing>,
    /// The first w where |L/(1+L)| = 1/sqrt(2), if below the Nyquist frequency.
    pub bandwidth: Option<f64>,
}

impl Margins {
    /// The phase margin smallest in magnitude, with its crossover.
    pub fn phase_margin(&self) -> Option<&Crossing> {
        self.gain_crossovers.iter().min_by(|a, b| a.value.abs().total_cmp(&b.value.abs()))
    }

    /// The gain margin whose |log GM| is smallest, with its phase crossover.
    pub fn gain_margin(&self) -> Option<&Crossing> {
        self.phase_crossovers.iter().min_by(|a, b| a.value.ln().abs().total_cmp(&b.value.ln().abs()))
    }

    /// The smallest distance of L from -1, with its frequency.
    pub fn stability_margin(&self) -> Option<&Crossing> {
        self.stability.iter().min_by(|a, b| a.value.total_cmp(&b.value))
    }

    /// The sensitivity peak Ms = 1/min |1 + L|.
    pub fn ms(&self) -> Option<f64> {
        self.stability_margin().map(|c| 1.0 / c.value)
    }
}

/// `n` frequencies [rad/s] spaced logarithmically from `lo` to just below the Nyquist
/// frequency of `dt`.
pub fn grid(lo: f64, dt: f64, n: usize) -> Vec<f64> {
    let hi = PI / dt * (1.0 - 1e-9);
    (0..n).map(|i| lo * (hi / lo).powf(i as f64 / (n - 1) as f64)).collect()
}

/// The root of `f` between `a` and `b` (f(a), f(b) of opposite signs), to the last bits.
fn bisect(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let fa = f(a);
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if m <= a || m >= b {
            break;
        }
        if (f(m) > 0.0) == (fa > 0.0) {
            a = m;
        } else {
            b = m;
        }
    }
    0.5 * (a + b)
}

/// The minimum of `f` in [a, b] by golden-section search.
fn golden(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    for _ in 0..200 {
        if f(c) < f(d) {
            b = d;
        } else {
            a = c;
        }
        c = b - g * (b - a);
        d = a + g * (b - a);
        if b - a <= 1e-15 * b {
            break;
        }
    }
    0.5 * (a + b)
}

/// The margins of `l` over (0, pi/dt), scanned on 200,000 logarithmic points from
/// 1e-4 rad/s.
pub fn margins(l: &Tf) -> Margins {
    margins_on(|x| l.at(x), &grid(1e-4, l.dt, 200_000))
}

/// The margins of the frequency response `l` [rad/s -> L] over the ascending grid `w`:
/// every crossing between two grid points, refined by bisection (golden section for the
/// minima of |1 + L|) on `l` itself.
pub fn margins_on(l: impl Fn(f64) -> Complex64, w: &[f64]) -> Margins {
    let v: Vec<Complex64> = w.iter().map(|&x| l(x)).collect();
    let mag1 = |x: f64| l(x).norm() - 1.0;
    let imag = |x: f64| l(x).im;
    let dist = |x: f64| (l(x) + 1.0).norm();
    let closed = |x: f64| {
        let y = l(x);
        (y / (y + 1.0)).norm() - std::f64::consts::FRAC_1_SQRT_2
    };
    let mut m =
        Margins { gain_crossovers: vec![], phase_crossovers: vec![], stability: vec![], bandwidth: None };
    for i in 1..w.len() {
        let (a, b) = (v[i - 1], v[i]);
        if (a.norm() - 1.0) * (b.norm() - 1.0) < 0.0 {
            let x = bisect(mag1, w[i - 1], w[i]);
            let phase = l(x).arg().to_degrees().rem_euclid(360.0) - 180.0;
            m.gain_crossovers.push(Crossing { w: x, value: phase });
        }
        if a.im * b.im < 0.0 && (a.re < 0.0 || b.re < 0.0) {
            let x = bisect(imag, w[i - 1], w[i]);
            let y = l(x);
            if y.re < 0.0 {
                m.phase_crossovers.push(Crossing { w: x, value: 1.0 / y.norm() });
            }
        }
        if m.bandwidth.is_none() && closed(w[i - 1]) * closed(w[i]) < 0.0 {
            m.bandwidth = Some(bisect(closed, w[i - 1], w[i]));
        }
        if i + 1 < w.len() {
            let (d0, d1, d2) = ((a + 1.0).norm(), (b + 1.0).norm(), (v[i + 1] + 1.0).norm());
            if d1 < d0 && d1 <= d2 {
                let x = golden(dist, w[i - 1], w[i + 1]);
                m.stability.push(Crossing { w: x, value: dist(x) });
            }
        }
    }
    m
}

/// Hz from rad/s.
pub fn hz(w: f64) -> f64 {
    w / (2.0 * PI)
}

#[cfg(test)]
mod tests {
    use super::*;
    use wafer_core::control::pid::Pid;
    use wafer_core::control::{Controller, Sample};

    #[test]
    fn the_controllers_transfer_function_is_the_implemented_law() {
        // The PID's response to a unit error impulse (no saturation) is C(z)'s impulse response.
        let mut p = PidParams::default();
        p.common.current_limit = 1e9;
        let mut pid = Pid::new(p).unwrap();
        let c = pid_controller(&p);
        let h = c.impulse(200);
        for (k, want) in h.iter().enumerate() {
            let s = Sample {
                position_measured: 0.0,
                reference_position: if k == 0 { 1.0 } else { 0.0 },
                reference_velocity: 0.0,
                reference_acceleration: 0.0,
            };
            let got = pid.step(&s).unwrap().current;
            assert!((got - want).abs() <= 1e-9 * want.abs().max(1.0), "k = {k}: law {got}, C(z) {want}");
        }
    }

    #[test]
    fn the_zoh_plant_samples_the_continuous_step_response() {
        // Step response of b/(s (s - a)): p(t) = b/a^2 (e^{a t} - 1 - a t). The difference
        // equation of a step into P_d has a triple pole at z = 1, so its rounding grows like
        // k^2: 500 samples keep it below 1e-10.
        let (a, b, t) = (-1.092, 3.9124, 1e-3);
        let p = zoh_nominal_plant(a, b, t);
        let step = Tf { num: vec![1.0, 0.0], den: vec![1.0, -1.0], dt: t }.then(&p);
        for (k, y) in step.impulse(500).iter().enumerate() {
            let tk = k as f64 * t;
            let want = b / (a * a) * ((a * tk).exp() - 1.0 - a * tk);
            assert!((y - want).abs() <= 1e-10 * want.abs().max(1e-9), "k = {k}: {y} vs {want}");
        }
    }

    #[test]
    fn the_smc_transfer_function_is_the_law_inside_the_boundary_layer() {
        use wafer_core::control::smc::Smc;
        let mut p = SmcParams::default();
        p.common.current_limit = 1e9;
        let mut smc = Smc::new(p).unwrap();
        let c = smc_controller(&p).unwrap();
        // A position impulse small enough to stay inside the boundary layer: u = -C(z) y.
        let y0 = 1e-8;
        let h = c.impulse(5);
        for (k, want) in h.iter().enumerate() {
            let s = Sample {
                position_measured: if k == 0 { y0 } else { 0.0 },
                reference_position: 0.0,
                reference_velocity: 0.0,
                reference_acceleration: 0.0,
            };
            let got = smc.step(&s).unwrap().current;
            // The first sample has no previous error: e' = 0 there, as the law's history starts.
            let want = if k == 0 {
                -(p.gain * p.lambda / (p.common.b_nominal * p.boundary_layer)) * y0
            } else {
                -want * y0
            };
            assert!((got - want).abs() <= 1e-9 * want.abs().max(1e-12), "k = {k}: law {got}, -C(z) y {want}");
        }
    }

    #[test]
    fn the_default_pid_loop_crosses_over_near_its_design_frequency_with_its_design_margin() {
        let p = PidParams::default();
        let (_, _, l) = pid_loop(&p);
        let m = margins(&l);
        let pm = m.phase_margin().unwrap();
        // The design puts |C P| = 1 at 30 Hz in continuous time; the sampled loop crosses
        // within a few per cent of it, and its exact margin is close to the design's
        // 1.5-sample approximation.
        assert!((hz(pm.w) - 30.0).abs() < 1.5, "crossover {} Hz", hz(pm.w));
        let approx = p.phase_margin(1.5).unwrap();
        assert!((pm.value - approx).abs() < 1.0, "PM {} deg, 1.5-sample approximation {approx}", pm.value);
        // At the crossover |L| = 1 to the last bits.
        assert!((l.at(pm.w).norm() - 1.0).abs() < 1e-12);
        let ms = m.ms().unwrap();
        assert!(ms > 1.0 && ms < 3.0, "Ms {ms}");
        let bw = m.bandwidth.unwrap();
        assert!(hz(bw) > 30.0 && hz(bw) < 120.0, "bandwidth {} Hz", hz(bw));
    }
}
