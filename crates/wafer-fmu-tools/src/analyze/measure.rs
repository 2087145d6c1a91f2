//! The plant's frequency response measured through the FMU, in the master: any plant the
//! loop takes (FMI 2.0 or 3.0, Co-Simulation or Model Exchange), from its current [A, after
//! the map] to its measured position [m].
//!
//! The master closes a low-bandwidth stabiliser around the plant to hold the operating point
//! (a double integrator left alone drifts away) and adds a periodic excitation r to the
//! current, at a fixed step h with the current held over each step:
//!
//! ```text
//! u_n = u_ff - k_p (y_n - v0 t_n) - k_d (y'_n - v0) + r_n,   y'_n = (y_n - y_{n-1}) / h
//! k_p = w_s^2 / B_bar,  k_d = (2 w_s + A_bar) / B_bar,  u_ff = -A_bar v0 / B_bar
//! r_n = sum_k a cos(2 pi k n / N + phi_k),  a = r_rms sqrt(2 / K)
//! ```
//!
//! the PD critically damped at w_s = 2 pi 1 Hz on the nominal model (far below the
//! frequencies of interest), v0 the operating velocity (0 at standstill), r a multisine of
//! K lines on a logarithmic grid of the bins k of one period N h = 1 s (1 Hz apart), with
//! random phases phi_k (a fixed seed). The first periods are discarded (transient of the
//! stabilised loop); over the P periods kept, with X_p(k) the DFT of period p at bin k,
//! (at a moving operating point after the drift of y - v0 t and of u removed as the line
//! through the first and last kept periods' means: position-dependent forces such as a
//! cable's spring change the operating point as the stage travels):
//!
//! ```text
//! S_ry(k) = (1/P) sum_p conj(R_p) Y_p,   S_ru(k) = (1/P) sum_p conj(R_p) U_p
//! P(k)    = S_ry / S_ru                                  (indirect method)
//! gamma^2 = |S_ry|^2 / (S_rr S_yy)                       (coherence of y with r)
//! ```
//!
//! In closed loop the plant's input u is correlated with the noise on y through the
//! stabiliser, so S_yu/S_uu would be biased towards the stabiliser's inverse; r is
//! independent of the noise, and the ratio of the two cross-spectra with r is not. With the
//! input held over h and y sampled at n h, P(k) is the sampled-data response P_h(e^{j w h})
//! of the plant with its zero-order hold: at h = T it is exactly what the controller sees.
//! A coherence below 1 says that y is not periodic in r: noise, transients, nonlinearity.

use super::linear::StateSpace;
use crate::description::Start;
use crate::import::any::AnyFmu;
use crate::import::description::Interface;
use crate::master::{cs::CsPlant, me::MePlant, Plant, PlantMap, PlantOptions};
use num_complex::Complex64;
use std::collections::BTreeMap;
use std::f64::consts::PI;

/// Where the plant is held while it is measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatingPoint {
    /// The constant velocity v0 [m/s] the stage moves at (0: standstill).
    pub velocity: f64,
}

/// The largest |v0| accepted [m/s]: 30 times the scan velocity of the paper (0.032 m/s).
pub const MAX_VELOCITY: f64 = 1.0;

impl Default for OperatingPoint {
    /// Standstill: the stage held at position 0.
    fn default() -> Self {
        OperatingPoint { velocity: 0.0 }
    }
}

impl OperatingPoint {
    /// Parses `standstill` or `velocity=V` (V in m/s, |V| <= [`MAX_VELOCITY`]).
    pub fn parse(text: &str) -> Result<OperatingPoint, String> {
        let t = text.trim();
        if t == "standstill" {
            return Ok(OperatingPoint::default());
        }
        let expected =
            format!("expected standstill or velocity=V with V in [-{MAX_VELOCITY}, {MAX_VELOCITY}] m/s");
        let v =
            t.strip_prefix("velocity=").ok_or_else(|| format!("--operating-point {t}: {expected}"))?.trim();
        let v: f64 =
            v.parse().map_err(|_| format!("--operating-point {t}: {v:?} is not a number; {expected}"))?;
        if !(v.is_finite() && v.abs() <= MAX_VELOCITY) {
            return Err(format!("--operating-point {t}: velocity {v} m/s is out of range; {expected}"));
        }
        Ok(OperatingPoint { velocity: v })
    }

    /// In words: "standstill at 0 m" or "constant velocity 0.032 m/s".
    pub fn describe(&self) -> String {
        if self.velocity == 0.0 {
            "standstill at position 0".into()
        } else {
            format!("constant velocity {} m/s from position 0", self.velocity)
        }
    }
}

/// The excitation and its timing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Excitation {
    /// RMS of the multisine current [A].
    pub rms: f64,
    /// One period N h [s]; the lines are its harmonics.
    pub period: f64,
    /// Periods discarded at the start.
    pub settle_periods: usize,
    /// Periods averaged.
    pub periods: usize,
    /// Lines asked for (log-spaced; fewer after rounding to distinct bins).
    pub lines: usize,
    /// Highest line as a fraction of the Nyquist frequency of the step.
    pub top: f64,
    /// Stabiliser bandwidth [Hz].
    pub stabiliser_hz: f64,
    /// Largest |y - v0 t| [m] before the stabilised loop counts as not settling.
    pub max_excursion: f64,
}

impl Default for Excitation {
    fn default() -> Self {
        Excitation {
            rms: 0.1,
            period: 1.0,
            settle_periods: 3,
            periods: 4,
            lines: 160,
            top: 0.98,
            stabiliser_hz: 1.0,
            max_excursion: 0.05,
        }
    }
}

/// A measured frequency response: sampled-data at step h.
#[derive(Debug, Clone, PartialEq)]
pub struct Measured {
    /// The measurement's step h [s] (the input held over it).
    pub step: f64,
    /// Line frequencies [rad/s], ascending.
    pub w: Vec<f64>,
    /// P_h(e^{j w h}) at the lines [m/A].
    pub p: Vec<Complex64>,
    /// Coherence gamma^2 of y with r at the lines.
    pub coherence: Vec<f64>,
    pub excitation: Excitation,
    pub operating_point: OperatingPoint,
    /// The mean velocity over the periods kept [m/s].
    pub mean_velocity: f64,
    /// The largest |y - v0 t| seen [m].
    pub excursion: f64,
}

/// splitmix64: the phases' generator (a fixed seed: the same measurement each run).
fn splitmix(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

/// The bins of the lines: `lines` log-spaced from 1 to `top` times N/2, distinct.
pub fn bins(n: usize, lines: usize, top: f64) -> Vec<usize> {
    let hi = ((top * n as f64 / 2.0).floor() as usize).clamp(1, n / 2 - 1);
    let mut out: Vec<usize> =
        (0..lines).map(|i| (hi as f64).powf(i as f64 / (lines.max(2) - 1) as f64).round() as usize).collect();
    out.dedup();
    out
}

/// Which output of the plant is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// position_measured: what the controller sees (its sensor, sampled and held as it is).
    Measured,
    /// position: the true position (the measured one when the map has none), for the
    /// plant's own response above the sensor's sampling.
    True,
}

/// Measures `plant` (factors: the plant's input is current x `input_factor`, the loop's
/// position is its `output` x `output_factor`) at step `h`, with the stabiliser designed on
/// the nominal model (`a_bar`, `b_bar`). `what` names the plant in the errors.
#[allow(clippy::too_many_arguments)]
pub fn measure(
    plant: &mut dyn Plant,
    output: Output,
    input_factor: f64,
    output_factor: f64,
    h: f64,
    op: OperatingPoint,
    exc: &Excitation,
    nominal: (f64, f64),
    what: &str,
) -> Result<Measured, String> {
    let n = (exc.period / h).round() as usize;
    if n < 8 || ((n as f64) * h - exc.period).abs() > 1e-9 * exc.period {
        return Err(format!(
            "measurement step {h} s: expected a step that divides the excitation period {} s into at least 8",
            exc.period
        ));
    }
    let k = bins(n, exc.lines, exc.top);
    let mut seed = 0x5EED_u64;
    let phases: Vec<f64> = k.iter().map(|_| 2.0 * PI * splitmix(&mut seed)).collect();
    let amp = exc.rms * (2.0 / k.len() as f64).sqrt();
    let r: Vec<f64> = (0..n)
        .map(|i| {
            k.iter()
                .zip(&phases)
                .map(|(&kk, &ph)| amp * (2.0 * PI * ((kk * i) % n) as f64 / n as f64 + ph).cos())
                .sum()
        })
        .collect();
    let (a_bar, b_bar) = nominal;
    let ws = 2.0 * PI * exc.stabiliser_hz;
    let (kp, kd, uff) = (ws * ws / b_bar, (2.0 * ws + a_bar) / b_bar, -a_bar * op.velocity / b_bar);
    let total = (exc.settle_periods + exc.periods) * n;
    let at = |t: f64, e: crate::import::host::HostError| format!("{what} at t = {t} s: {e}");
    plant.initialize(total as f64 * h).map_err(|e| at(0.0, e))?;
    let (mut y, mut u, mut rr) =
        (Vec::with_capacity(total), Vec::with_capacity(total), Vec::with_capacity(total));
    let mut out = [0.0; 2];
    let mut previous = None;
    let mut excursion: f64 = 0.0;
    for i in 0..total {
        let t = i as f64 * h;
        plant.outputs(&mut out).map_err(|e| at(t, e))?;
        let yi = out[if output == Output::True { 1 } else { 0 }] * output_factor;
        let dev = yi - op.velocity * t;
        excursion = excursion.max(dev.abs());
        if !(dev.abs() <= exc.max_excursion) {
            return Err(format!(
                "{what}: the stabilised loop does not settle: |position - {} m/s x t| = {:e} m at t = {t} s; \
                 expected it within {} m (the stabiliser is a PD at {} Hz on the nominal model A_bar = {a_bar}, \
                 B_bar = {b_bar}: check --map current=NAME*FACTOR and position_measured=NAME*FACTOR, the signs \
                 and units of the plant)",
                op.velocity, dev.abs(), exc.max_excursion, exc.stabiliser_hz
            ));
        }
        let v = previous.map_or(op.velocity, |p| (yi - p) / h);
        previous = Some(yi);
        let ui = uff - kp * dev - kd * (v - op.velocity) + r[i % n];
        y.push(dev);
        u.push(ui);
        rr.push(r[i % n]);
        plant.set_input(t, ui * input_factor).map_err(|e| at(t, e))?;
        plant.advance(t, h).map_err(|e| at(t, e))?;
    }
    plant.terminate().map_err(|e| at(total as f64 * h, e))?;
    let first = exc.settle_periods * n;
    let p_count = exc.periods;
    // Drift (moving operating points only): the line through the first and last kept
    // periods' means, removed.
    let detrend = |x: &mut [f64]| {
        if p_count < 2 || op.velocity == 0.0 {
            return;
        }
        let mean = |p: usize| x[first + p * n..first + (p + 1) * n].iter().sum::<f64>() / n as f64;
        let slope = (mean(p_count - 1) - mean(0)) / ((p_count - 1) * n) as f64;
        for (i, v) in x.iter_mut().enumerate() {
            *v -= slope * i as f64;
        }
    };
    detrend(&mut y);
    detrend(&mut u);
    let mean_velocity = {
        let (a, b) = (first, total - 1);
        op.velocity + (y[b] - y[a]) / ((b - a) as f64 * h)
    };
    let twiddle: Vec<Complex64> =
        (0..n).map(|m| Complex64::from_polar(1.0, -2.0 * PI * m as f64 / n as f64)).collect();
    let dft = |x: &[f64], kk: usize| -> Complex64 {
        let mut acc = Complex64::new(0.0, 0.0);
        let mut m = 0usize;
        for v in x {
            acc += twiddle[m] * v;
            m = (m + kk) % n;
        }
        acc
    };
    let (mut w, mut p, mut coherence) = (vec![], vec![], vec![]);
    for &kk in &k {
        let (mut sry, mut sru, mut srr, mut syy) =
            (Complex64::new(0.0, 0.0), Complex64::new(0.0, 0.0), 0.0, 0.0);
        for per in 0..p_count {
            let range = first + per * n..first + (per + 1) * n;
            let (rp, yp, up) = (dft(&rr[range.clone()], kk), dft(&y[range.clone()], kk), dft(&u[range], kk));
            sry += rp.conj() * yp;
            sru += rp.conj() * up;
            srr += rp.norm_sqr();
            syy += yp.norm_sqr();
        }
        w.push(2.0 * PI * kk as f64 / (n as f64 * h));
        p.push(sry / sru);
        coherence.push(sry.norm_sqr() / (srr * syy));
    }
    Ok(Measured { step: h, w, p, coherence, excitation: *exc, operating_point: op, mean_velocity, excursion })
}

/// [`measure`] on an instance of `fmu` (as opened: Co-Simulation or Model Exchange, the
/// latter integrated with `options`' tolerances), with its start values `params`.
#[allow(clippy::too_many_arguments)]
pub fn measure_fmu(
    fmu: &AnyFmu,
    map: &PlantMap,
    params: &BTreeMap<String, Start>,
    options: &PlantOptions,
    output: Output,
    h: f64,
    op: OperatingPoint,
    exc: &Excitation,
    nominal: (f64, f64),
) -> Result<Measured, String> {
    let what = format!("--plant {}", fmu.description().model_name);
    let mut plant: Box<dyn Plant + '_> = match fmu.interface() {
        Interface::CoSimulation => {
            Box::new(CsPlant::new(fmu, map, params, true).map_err(|e| format!("{what}: {e}"))?)
        }
        Interface::ModelExchange => Box::new(
            MePlant::new(fmu, map, params, true, options.tolerances).map_err(|e| format!("{what}: {e}"))?,
        ),
    };
    let factor = match output {
        Output::Measured => map.position_measured.factor,
        Output::True => map.position.as_ref().unwrap_or(&map.position_measured).factor,
    };
    measure(plant.as_mut(), output, map.current.factor, factor, h, op, exc, nominal, &what)
}

/// A linear model run as a plant (exact ZOH at the step asked for): the estimator's test
/// bench, and a reference for what a measurement should give.
pub struct LinearPlant {
    model: StateSpace,
    x: nalgebra::DVector<f64>,
    u: f64,
    step: Option<(f64, super::linear::Discrete)>,
}

impl LinearPlant {
    pub fn new(model: StateSpace) -> LinearPlant {
        let n = model.order();
        LinearPlant { model, x: nalgebra::DVector::zeros(n), u: 0.0, step: None }
    }
}

impl Plant for LinearPlant {
    fn initialize(&mut self, _stop: f64) -> Result<(), crate::import::host::HostError> {
        Ok(())
    }
    fn outputs(&mut self, y: &mut [f64; 2]) -> Result<(), crate::import::host::HostError> {
        let v = self.model.c.dot(&self.x) + self.model.d * self.u;
        *y = [v, v];
        Ok(())
    }
    fn set_input(&mut self, _t: f64, value: f64) -> Result<(), crate::import::host::HostError> {
        self.u = value;
        Ok(())
    }
    fn advance(&mut self, _t: f64, h: f64) -> Result<(), crate::import::host::HostError> {
        if self.step.as_ref().is_none_or(|(s, _)| *s != h) {
            self.step = Some((h, self.model.zoh(h)));
        }
        let (_, d) = self.step.as_ref().expect("set above");
        self.x = &d.phi * &self.x + &d.gamma * self.u;
        Ok(())
    }
    fn terminate(&mut self) -> Result<(), crate::import::host::HostError> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_indirect_estimate_of_a_linear_plant_is_its_zoh_response() {
        // A plant unlike the nominal model (other gain and damping) in the stabilised loop:
        // the estimate is its exact sampled response, to the transient's level.
        let model = StateSpace::nominal(-1.42, 3.3255);
        let h = 1e-3;
        let mut plant = LinearPlant::new(model.clone());
        let exc = Excitation::default();
        let m = measure(
            &mut plant,
            Output::Measured,
            1.0,
            1.0,
            h,
            OperatingPoint::default(),
            &exc,
            (-1.092, 3.9124),
            "test",
        )
        .unwrap();
        let d = model.zoh(h);
        assert!(m.w.len() > 100, "{} lines", m.w.len());
        for ((w, p), c) in m.w.iter().zip(&m.p).zip(&m.coherence) {
            let want = d.at(*w);
            assert!((p - want).norm() <= 1e-3 * want.norm(), "f = {} Hz: {p} vs {want}", w / (2.0 * PI));
            assert!(*c > 1.0 - 1e-6, "coherence {c}");
        }
    }

    #[test]
    fn a_moving_operating_point_is_held_and_its_drift_removed() {
        let model = StateSpace::nominal(-1.42, 3.3255);
        let mut plant = LinearPlant::new(model.clone());
        let op = OperatingPoint { velocity: 0.032 };
        let m = measure(
            &mut plant,
            Output::Measured,
            1.0,
            1.0,
            1e-3,
            op,
            &Excitation::default(),
            (-1.092, 3.9124),
            "test",
        )
        .unwrap();
        assert!((m.mean_velocity - 0.032).abs() < 1e-3 * 0.032, "mean velocity {}", m.mean_velocity);
        let d = model.zoh(1e-3);
        for (w, p) in m.w.iter().zip(&m.p) {
            assert!(
                (p - d.at(*w)).norm() <= 1e-3 * d.at(*w).norm(),
                "f = {} Hz: {p} vs {}",
                w / (2.0 * PI),
                d.at(*w)
            );
        }
    }

    #[test]
    fn a_loop_that_does_not_settle_is_refused_with_the_range() {
        // The sign of the input reversed: the stabiliser pushes the stage away.
        let mut plant = LinearPlant::new(StateSpace::nominal(-1.092, 3.9124));
        let e = measure(
            &mut plant,
            Output::Measured,
            -1.0,
            1.0,
            1e-3,
            OperatingPoint::default(),
            &Excitation::default(),
            (-1.092, 3.9124),
            "P",
        )
        .unwrap_err();
        assert!(e.contains("does not settle") && e.contains("expected it within 0.05 m"), "{e}");
    }

    #[test]
    fn operating_points_out_of_range_are_refused() {
        assert_eq!(OperatingPoint::parse("velocity=0.032").unwrap().velocity, 0.032);
        assert_eq!(OperatingPoint::parse("standstill").unwrap().velocity, 0.0);
        for bad in ["velocity=2", "speed=1", "velocity=x"] {
            let e = OperatingPoint::parse(bad).unwrap_err();
            assert!(e.contains("expected standstill or velocity=V with V in [-1, 1] m/s"), "{e}");
        }
    }
}
