//! The loop on a plant of the user's: the plant's frequency response from one of two
//! sources, and the margins of the controllers' loops on it.
//!
//! * **linear**: a state-space model ([`linear::StateSpace`]); the controller sees its exact
//!   ZOH equivalent `P_d(e^{j w T})`, the Bode plot shows `P(j w)`. The crossings are found as
//!   on the nominal model (200,000 logarithmic points, bisection to the last bits).
//! * **measured** ([`measure`]): two runs through the FMU, one at the controller's period T
//!   (the sampled-data response `P_d` the loop analysis uses, lines from 1 Hz to 0.98 times
//!   the Nyquist frequency) and one at h = T/10 (the plant's response up to 0.98 times the
//!   Nyquist frequency of h, so that modes above 1/(2T) are seen; of the true position, the
//!   measured one when the map has none: a sensor sampled at T would hide them). Between the lines the
//!   response is interpolated relative to the nominal model N (its ZOH equivalent at the
//!   same step), linearly in ln w:
//!
//! ```text
//! P(w) = N(w) exp(q(w)),   q = ln(P_meas / N) at the lines (arg unwrapped), linear in ln w
//! ```
//!
//!   exact for the nominal model itself; for the project's plant (Ke/M, Kv/M 15 % and 30 %
//!   off the nominal) the margins from the lines are within 1e-3 deg and 1e-4 relative of
//!   the exact ones (a test measures it). The continuous response for the Bode plot is the
//!   run at h with the hold taken out the same way: `P(j w) = N_c(j w) exp(q_h(w))` with `N_c`
//!   the nominal model's continuous response: exact for the nominal model, within 1e-3 for
//!   the project's plant (0.01 dB), otherwise off by the aliases of the hold at h (relative size about
//!   (f h)^2 for a plant falling as 1/w^2). Crossings are found only within the measured
//!   band.
//!
//! The laws' linear views: PID is linear (its Tustin `C(z)`, `L = z^-1 C P_d`); SMC is
//! linear inside its boundary layer (`super::smc_controller`: a PD in the measured position,
//! valid while |s| < phi and the current is below its limit); FOSTA and ANN-FSA have no
//! linear view ([`NO_LINEAR_VIEW`]).

use super::linear::{Discrete, StateSpace};
use super::measure::Measured;
use super::{grid, margins_on, Margins, Tf};
use crate::import::description::{Description, Interface};
use num_complex::Complex64;
use std::f64::consts::PI;
use wafer_core::control::pid::PidParams;

/// Why FOSTA and ANN-FSA get no margins.
pub const NO_LINEAR_VIEW: &str = "FOSTA and ANN-FSA have no linear view: their laws contain sig^a(e) = |e|^a sgn(e) \
     (a = 1/2 by default) and the super-twisting term |z|^(1/2) sgn(z), whose slopes are infinite at the operating \
     point e = z = 0, and ANN-FSA adds a network that adapts; no transfer function describes them there, so no \
     margins are given (a describing-function or time-domain robustness test is the honest check)";

/// A measured response prepared for interpolation against a reference `N`.
#[derive(Debug, Clone)]
pub struct Interpolated {
    pub data: Measured,
    /// The reference at the data's step (the nominal model's ZOH equivalent).
    reference: Discrete,
    ln_w: Vec<f64>,
    q: Vec<Complex64>,
}

impl Interpolated {
    pub fn new(data: Measured, reference: &StateSpace) -> Interpolated {
        let reference = reference.zoh(data.step);
        let ln_w: Vec<f64> = data.w.iter().map(|w| w.ln()).collect();
        let mut q: Vec<Complex64> =
            data.w.iter().zip(&data.p).map(|(&w, p)| (p / reference.at(w)).ln()).collect();
        for i in 1..q.len() {
            let mut im = q[i].im;
            while im - q[i - 1].im > PI {
                im -= 2.0 * PI;
            }
            while im - q[i - 1].im < -PI {
                im += 2.0 * PI;
            }
            q[i].im = im;
        }
        Interpolated { data, reference, ln_w, q }
    }

    /// ln(P/N) at `w` (inside the band; clamped to its ends outside).
    fn ratio(&self, w: f64) -> Complex64 {
        let x = w.ln();
        let n = self.ln_w.len();
        if x <= self.ln_w[0] {
            return self.q[0];
        }
        if x >= self.ln_w[n - 1] {
            return self.q[n - 1];
        }
        let i = self.ln_w.partition_point(|&v| v <= x) - 1;
        let s = (x - self.ln_w[i]) / (self.ln_w[i + 1] - self.ln_w[i]);
        self.q[i] + (self.q[i + 1] - self.q[i]) * s
    }

    /// The sampled-data response at the data's step.
    pub fn sampled(&self, w: f64) -> Complex64 {
        self.reference.at(w) * self.ratio(w).exp()
    }

    /// The band [rad/s].
    pub fn band(&self) -> (f64, f64) {
        (self.data.w[0], *self.data.w.last().expect("lines"))
    }
}

/// Where the plant's response comes from.
#[derive(Debug, Clone)]
pub enum Source {
    /// A state-space model; `origin` says which (the nominal model, a file, a linearisation)
    /// in a sentence, `short` in the words of the table's title, `point` its operating point
    /// (`None`: a model of its own, valid anywhere).
    Linear { model: StateSpace, sampled: Discrete, origin: String, short: String, point: Option<String> },
    /// Measured through the FMU: at the controller's period, and at the finer step.
    Measured { at_period: Interpolated, fine: Interpolated },
}

/// A mode of the plant: frequency [Hz], damping (linear models), |P| there [m/A].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mode {
    pub frequency: f64,
    pub damping: Option<f64>,
    pub magnitude: f64,
}

/// The plant's frequency response as the analysis uses it.
#[derive(Debug, Clone)]
pub struct PlantResponse {
    /// The plant's name and kind, in words.
    pub plant: String,
    pub source: Source,
    /// The controller's period T [s].
    pub dt: f64,
    /// The nominal model (A_bar, B_bar), the reference of the interpolation and of the plots.
    pub nominal: StateSpace,
}

impl PlantResponse {
    pub fn linear(plant: String, model: StateSpace, origin: String, dt: f64, nominal: StateSpace) -> Self {
        let sampled = model.zoh(dt);
        let source = Source::Linear { model, sampled, origin, short: "linear model".into(), point: None };
        PlantResponse { plant, source, dt, nominal }
    }

    /// The linearisation `model` of an FMU at the operating point `point` (in words),
    /// obtained as `method` says.
    pub fn linearised(
        plant: String,
        model: StateSpace,
        method: &str,
        point: String,
        dt: f64,
        nominal: StateSpace,
    ) -> Self {
        let sampled = model.zoh(dt);
        let short = format!("linearised by {method} at {point}");
        let origin = format!("the FMU {short}");
        PlantResponse {
            plant,
            source: Source::Linear { model, sampled, origin, short, point: Some(point) },
            dt,
            nominal,
        }
    }

    pub fn measured(plant: String, at_period: Measured, fine: Measured, nominal: StateSpace) -> Self {
        let dt = at_period.step;
        let (at_period, fine) = (Interpolated::new(at_period, &nominal), Interpolated::new(fine, &nominal));
        PlantResponse { plant, source: Source::Measured { at_period, fine }, dt, nominal }
    }

    /// P_d(e^{j w T}): what the controller sees.
    pub fn sampled(&self, w: f64) -> Complex64 {
        match &self.source {
            Source::Linear { sampled, .. } => sampled.at(w),
            Source::Measured { at_period, .. } => at_period.sampled(w),
        }
    }

    /// P(j w), for the Bode plot.
    pub fn continuous(&self, w: f64) -> Complex64 {
        match &self.source {
            Source::Linear { model, .. } => model.continuous(w),
            Source::Measured { fine, .. } => self.nominal.continuous(w) * fine.ratio(w).exp(),
        }
    }

    /// The grid the loop's crossings are scanned on [rad/s].
    pub fn loop_grid(&self) -> Vec<f64> {
        match &self.source {
            Source::Linear { .. } => grid(1e-4, self.dt, 200_000),
            Source::Measured { at_period, .. } => {
                let (lo, hi) = at_period.band();
                (0..20_000).map(|i| lo * (hi / lo).powf(f64::from(i) / 19_999.0)).collect()
            }
        }
    }

    /// The band of the continuous response [rad/s].
    pub fn continuous_band(&self) -> (f64, f64) {
        match &self.source {
            Source::Linear { model, .. } => {
                // Up to 10 times the Nyquist frequency, or above the fastest mode.
                let fastest = model.a.complex_eigenvalues().iter().map(|l| l.norm()).fold(0.0, f64::max);
                (2.0 * PI * 0.1, (10.0 * PI / self.dt).max(2.0 * fastest))
            }
            Source::Measured { fine, .. } => fine.band(),
        }
    }

    /// The plant's lightly damped modes: the complex eigenvalue pairs of A (linear), or, in
    /// the fine measured run, each peak of |P/N| (the plant relative to the nominal rigid-body
    /// model) that stands 1 dB above its surroundings, its frequency and damping from a
    /// second-order rational fit around it ([`fit_mode`]).
    pub fn modes(&self) -> Vec<Mode> {
        match &self.source {
            Source::Linear { model, .. } => {
                let mut v: Vec<Mode> = model
                    .a
                    .complex_eigenvalues()
                    .iter()
                    .filter(|l| l.im > 0.0)
                    .map(|l| {
                        let wn = l.norm();
                        Mode {
                            frequency: wn / (2.0 * PI),
                            damping: Some(-l.re / wn),
                            magnitude: model.continuous(wn).norm(),
                        }
                    })
                    .collect();
                v.sort_by(|a, b| a.frequency.total_cmp(&b.frequency));
                v
            }
            Source::Measured { fine, .. } => {
                let d = &fine.data;
                let r: Vec<f64> = fine.q.iter().map(|q| q.re).collect();
                let mut out = vec![];
                for i in 1..r.len().saturating_sub(1) {
                    if !(r[i] > r[i - 1] && r[i] >= r[i + 1]) {
                        continue;
                    }
                    // Stands 1 dB above |P/N| a factor 1.5 either side: a mode, not a ripple.
                    let around = |f: f64| fine.ratio(d.w[i] * f).re;
                    if r[i] - around(1.5).max(around(1.0 / 1.5)) < 10f64.ln() / 20.0 {
                        continue;
                    }
                    if let Some((wn, zeta)) = fit_mode(&d.w, &fine.q, d.w[i]) {
                        out.push(Mode {
                            frequency: wn / (2.0 * PI),
                            damping: Some(zeta),
                            magnitude: self.continuous(wn).norm(),
                        });
                    }
                }
                out
            }
        }
    }

    /// How the response was obtained, in one paragraph.
    pub fn how(&self) -> String {
        match &self.source {
            Source::Linear { origin, model, .. } => format!(
                "linear: {origin} ({} states); the controller sees its zero-order-hold equivalent at T = {} s, \
                 exp([A B; 0 0] T); the Bode plot shows C (jwI - A)^-1 B + D",
                model.order(),
                self.dt
            ),
            Source::Measured { at_period, fine } => {
                let (a, f) = (&at_period.data, &fine.data);
                let e = &a.excitation;
                let min_coh = |m: &Measured| m.coherence.iter().copied().fold(1.0, f64::min);
                format!(
                    "measured through the FMU in the master: a multisine current of {} A rms with random phases on {} \
                     log-spaced lines (harmonics of a {} s period, {:.4} Hz to {:.4} Hz) added to a PD stabiliser at {} Hz \
                     (critically damped on the nominal model), {} periods discarded and {} averaged, the indirect estimate \
                     P = S_ry/S_ru with the excitation r; the loop analysis uses the run at the controller's period T = {} s \
                     (the sampled-data response, minimum coherence {:.6}), the Bode plot the run at h = {} s with {} lines up \
                     to {:.1} Hz (minimum coherence {:.6}), the hold taken out relative to the nominal model; operating \
                     point {} (mean velocity measured {:.3e} m/s, largest excursion {:.3e} m)",
                    e.rms,
                    a.w.len(),
                    e.period,
                    a.w[0] / (2.0 * PI),
                    a.w.last().copied().unwrap_or(0.0) / (2.0 * PI),
                    e.stabiliser_hz,
                    e.settle_periods,
                    e.periods,
                    a.step,
                    min_coh(a),
                    f.step,
                    f.w.len(),
                    f.w.last().copied().unwrap_or(0.0) / (2.0 * PI),
                    min_coh(f),
                    a.operating_point.describe(),
                    a.mean_velocity,
                    a.excursion.max(f.excursion)
                )
            }
        }
    }
}

/// The measurement step of the fine run: a tenth of the controller's period.
pub const FINE_STEPS_PER_PERIOD: usize = 10;

/// Lines of the fine run: 1.4 % apart near 1.5 kHz, so that a peak as narrow as a mode
/// with damping 0.03 (half-power width 6 %) is located to well under 1 %.
pub const FINE_LINES: usize = 600;

/// Measures the plant `fmu` (opened for the interface of `options`, with its start values
/// `params` and mapping `map`) at the operating point `op`: one run at the controller's
/// period `p.common.sample_period`, one at a tenth of it, the stabiliser on the nominal
/// model of `p`.
pub fn measure_plant(
    fmu: &crate::import::any::AnyFmu,
    map: &crate::master::PlantMap,
    params: &std::collections::BTreeMap<String, crate::description::Start>,
    options: &crate::master::PlantOptions,
    p: &PidParams,
    op: super::measure::OperatingPoint,
) -> Result<PlantResponse, String> {
    use super::measure::{measure_fmu, Excitation, Output};
    let d = fmu.description();
    let kind = match fmu.interface() {
        crate::import::description::Interface::CoSimulation => "Co-Simulation",
        crate::import::description::Interface::ModelExchange => "Model Exchange",
    };
    let name = format!("{}, FMI {} {kind}", d.model_name, if d.is_fmi3() { "3.0" } else { "2.0" });
    let (t, a, b) = (p.common.sample_period, p.common.a_nominal, p.common.b_nominal);
    let exc = Excitation::default();
    let at_period = measure_fmu(fmu, map, params, options, Output::Measured, t, op, &exc, (a, b))?;
    let fine_exc = Excitation { lines: FINE_LINES, ..exc };
    let fine = measure_fmu(
        fmu,
        map,
        params,
        options,
        Output::True,
        t / FINE_STEPS_PER_PERIOD as f64,
        op,
        &fine_exc,
        (a, b),
    )?;
    Ok(PlantResponse::measured(name, at_period, fine, StateSpace::nominal(a, b)))
}

/// Where an FMU plant's response comes from (`analyze --response`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResponseSource {
    /// Measured through the FMU ([`measure_plant`]).
    Measured,
    /// Linearised at the operating point ([`linearise_plant`]).
    Linearised,
}

impl ResponseSource {
    /// Parses `measured` or `linearised` (`linearized` also).
    pub fn parse(text: &str) -> Result<ResponseSource, String> {
        match text.trim() {
            "measured" => Ok(ResponseSource::Measured),
            "linearised" | "linearized" => Ok(ResponseSource::Linearised),
            t => Err(format!("--response {t}: expected measured or linearised")),
        }
    }

    /// The default for the plant described by `d`, run through `interface`: linearised when
    /// the archive has a Model Exchange interface and either that interface is the one run or
    /// its description declares directional derivatives for it; else measured.
    pub fn default_for(d: &Description, interface: Interface) -> ResponseSource {
        let me = d.model_exchange.is_some();
        if me
            && (interface == Interface::ModelExchange
                || d.provides_directional_derivatives(Interface::ModelExchange))
        {
            ResponseSource::Linearised
        } else {
            ResponseSource::Measured
        }
    }
}

/// Why the plant described by `d` cannot be linearised (`None`: it can).
pub fn not_linearisable(d: &Description) -> Option<String> {
    if d.model_exchange.is_none() {
        return Some(format!(
            "{} has no Model Exchange interface (it has {}); the linearisation takes the derivatives of a Model \
             Exchange FMU (A = df/dx, B = df/du); use --response measured",
            d.model_name,
            d.interfaces()
        ));
    }
    None
}

/// The current [A] at which the plant is linearised at `op`: the nominal model's holding
/// current `-A_bar v0 / B_bar` (0 at standstill). A plant whose force is linear in the
/// current has the same A, B, C, D at any current.
pub fn holding_current(p: &PidParams, op: super::measure::OperatingPoint) -> f64 {
    -p.common.a_nominal * op.velocity / p.common.b_nominal
}

/// The plant archive `path` linearised at the operating point `op` (position 0, velocity
/// v0, the current of [`holding_current`]) by [`crate::master::linearize::linearize`],
/// reduced to the loop's channel: the column of B of the mapped current (times its factor),
/// and the row of C and entry of D of the mapped position (times its factor; C = e_i when
/// the position is a state and no output), in SI units.
pub fn linearise_plant(
    path: &std::path::Path,
    map: &crate::master::PlantMap,
    params: &std::collections::BTreeMap<String, crate::description::Start>,
    p: &PidParams,
    op: super::measure::OperatingPoint,
) -> Result<PlantResponse, String> {
    use crate::master::linearize::{linearize, Method, OperatingPoint};
    let (d, _) = Description::read_archive(path)?;
    if let Some(why) = not_linearisable(&d) {
        return Err(format!("--response linearised: {why}"));
    }
    let current = holding_current(p, op);
    let lin =
        linearize(path, map, params, &OperatingPoint { position: 0.0, velocity: op.velocity, current })?;
    let iu = lin.inputs.iter().position(|n| *n == map.current.name).ok_or_else(|| {
        format!(
            "linearise {}: the mapped current {} is not a continuous Real input; its continuous inputs: {}",
            d.model_name,
            map.current.name,
            lin.inputs.join(", ")
        )
    })?;
    let y = map.position.as_ref().unwrap_or(&map.position_measured);
    let n = lin.states.len();
    let (c, dy): (Vec<f64>, f64) = if let Some(k) = lin.outputs.iter().position(|o| *o == y.name) {
        (lin.c[k].clone(), lin.d[k][iu])
    } else if let Some(k) = lin.states.iter().position(|x| *x == y.name) {
        ((0..n).map(|j| if j == k { 1.0 } else { 0.0 }).collect(), 0.0)
    } else {
        return Err(format!(
            "linearise {}: the mapped position {} is neither a Real output nor a state; outputs: {}; states: {}",
            d.model_name,
            y.name,
            lin.outputs.join(", "),
            lin.states.join(", ")
        ));
    };
    let (fu, fy) = (map.current.factor, y.factor);
    let b: Vec<f64> = lin.b.iter().map(|row| row[iu] * fu).collect();
    let c: Vec<f64> = c.iter().map(|x| x * fy).collect();
    let what = format!("the linearisation of {}", d.model_name);
    let model = StateSpace::from_rows(&lin.a, &b, &c, dy * fu * fy, &what)?;
    let method = match lin.method {
        Method::DirectionalDerivatives => "directional derivatives",
        Method::CentralDifferences => "central differences",
    };
    let point = if op.velocity == 0.0 {
        "standstill at position 0".to_string()
    } else {
        format!("velocity {} m/s at position 0, current {current:.6} A", op.velocity)
    };
    let kind = if d.is_fmi3() { "3.0" } else { "2.0" };
    let (t, a, bn) = (p.common.sample_period, p.common.a_nominal, p.common.b_nominal);
    Ok(PlantResponse::linearised(
        format!("{}, FMI {kind} Model Exchange", d.model_name),
        model,
        method,
        point,
        t,
        StateSpace::nominal(a, bn),
    ))
}

/// Order of the rational function fitted around a peak: the mode's pole pair and one more
/// pole for the smooth rest (an amplifier lag, the hold's phase).
const FIT_ORDER: usize = 3;

/// A mode near the peak `w_peak` of the ratio `exp(q)` = P/N: the rational function
/// H(x) = (b0 + b1 x + ... + b3 x^3)/(1 + a1 x + ... + a3 x^3), x = j w/w_peak, fitted to the
/// lines within 20 % of the peak by linear least squares, iterated as Sanathanan and Koerner
/// do (each row weighted by 1/|den| of the previous fit, minimising sum |num - H den|^2/|den|^2,
/// 8 iterations); the complex pole p nearest w_peak gives w_n = |p| and zeta = -Re p/|p|.
/// `None` when the fit gives no damped complex pole. On the StiffStage test plant (1.5 kHz,
/// zeta = 0.03, a 30 us lag) the fit gives the mode to 1e-4 and its damping to 1e-3.
fn fit_mode(w: &[f64], q: &[Complex64], w_peak: f64) -> Option<(f64, f64)> {
    use nalgebra::{DMatrix, DVector};
    let n = FIT_ORDER;
    let rows: Vec<(Complex64, Complex64)> = w
        .iter()
        .zip(q)
        .filter(|(&x, _)| x > w_peak / 1.2 && x < w_peak * 1.2)
        .map(|(&x, q)| (Complex64::new(0.0, x / w_peak), q.exp()))
        .collect();
    if rows.len() < 2 * n + 2 {
        return None;
    }
    let mut den = vec![1.0; rows.len()];
    let mut a = vec![0.0; n];
    for _ in 0..8 {
        // Unknowns [b0..bn, a1..an]: sum b_i x^i - H sum a_i x^i = H, each row over |den|.
        let mut m = DMatrix::<f64>::zeros(2 * rows.len(), 2 * n + 1);
        let mut rhs = DVector::<f64>::zeros(2 * rows.len());
        for (k, ((x, h), wt)) in rows.iter().zip(&den).enumerate() {
            for i in 0..=n {
                let c = x.powu(i as u32) / wt;
                m[(2 * k, i)] = c.re;
                m[(2 * k + 1, i)] = c.im;
            }
            for i in 1..=n {
                let c = -h * x.powu(i as u32) / wt;
                m[(2 * k, n + i)] = c.re;
                m[(2 * k + 1, n + i)] = c.im;
            }
            rhs[2 * k] = (h / wt).re;
            rhs[2 * k + 1] = (h / wt).im;
        }
        let sol = m.svd(true, true).solve(&rhs, 1e-300).ok()?;
        a = (1..=n).map(|i| sol[n + i]).collect();
        den = rows
            .iter()
            .map(|(x, _)| {
                (a.iter()
                    .enumerate()
                    .fold(Complex64::new(1.0, 0.0), |acc, (i, ai)| acc + x.powu(i as u32 + 1) * ai))
                .norm()
            })
            .collect();
    }
    if a[n - 1] == 0.0 {
        return None;
    }
    // Roots of 1 + a1 x + ... + an x^n: eigenvalues of the companion matrix of the monic form.
    let companion = DMatrix::<f64>::from_fn(n, n, |i, j| {
        if i == 0 {
            -(if j + 1 < n { a[n - 2 - j] } else { 1.0 }) / a[n - 1]
        } else if i == j + 1 {
            1.0
        } else {
            0.0
        }
    });
    companion
        .complex_eigenvalues()
        .iter()
        .map(|x| x * w_peak)
        .filter(|p| p.im > 0.0 && p.re < 0.0)
        .min_by(|p, r| (p.norm() - w_peak).abs().total_cmp(&(r.norm() - w_peak).abs()))
        .map(|p| (p.norm(), -p.re / p.norm()))
}

/// The margins of the loop `z^-1 c(z) P_d` on `plant`.
pub fn loop_margins(c: &Tf, plant: &PlantResponse) -> Margins {
    let l = |w: f64| Complex64::from_polar(1.0, -w * c.dt) * c.at(w) * plant.sampled(w);
    margins_on(l, &plant.loop_grid())
}

/// The PID's margins on `plant`.
pub fn pid_margins(p: &PidParams, plant: &PlantResponse) -> Margins {
    loop_margins(&super::pid_controller(p), plant)
}

#[cfg(test)]
mod tests {
    use super::super::measure::{measure, Excitation, LinearPlant, OperatingPoint, Output};
    use super::super::{margins, pid_loop};
    use super::*;

    fn measured(model: &StateSpace) -> PlantResponse {
        let exc = Excitation::default();
        let nominal = StateSpace::nominal(-1.092, 3.9124);
        let run = |h: f64, exc: &Excitation| {
            let mut p = LinearPlant::new(model.clone());
            measure(
                &mut p,
                Output::Measured,
                1.0,
                1.0,
                h,
                OperatingPoint::default(),
                exc,
                (-1.092, 3.9124),
                "test",
            )
            .unwrap()
        };
        let (a, f) = (run(1e-3, &exc), run(1e-4, &Excitation { lines: FINE_LINES, ..exc }));
        PlantResponse::measured("test".into(), a, f, nominal)
    }

    #[test]
    fn the_linear_source_of_the_nominal_model_gives_the_nominal_margins() {
        let p = PidParams::default();
        let plant = PlantResponse::linear(
            "nominal".into(),
            StateSpace::nominal(p.common.a_nominal, p.common.b_nominal),
            "the nominal model".into(),
            p.common.sample_period,
            StateSpace::nominal(p.common.a_nominal, p.common.b_nominal),
        );
        let (ours, want) = (pid_margins(&p, &plant), margins(&pid_loop(&p).2));
        let (a, b) = (ours.phase_margin().unwrap(), want.phase_margin().unwrap());
        assert!((a.value - b.value).abs() < 1e-9 && (a.w - b.w).abs() < 1e-9 * b.w, "{a:?} vs {b:?}");
        assert!((ours.ms().unwrap() - want.ms().unwrap()).abs() < 1e-9);
    }

    #[test]
    fn margins_from_measured_data_match_the_exact_ones_of_the_project_plant() {
        // The project's plant with its effects off: Ke/M = 3.32554, Kv/M = 1.4196.
        let model = StateSpace::nominal(-1.4196, 3.32554);
        let plant = measured(&model);
        let p = PidParams::default();
        let exact = PlantResponse::linear("x".into(), model, "x".into(), 1e-3, plant.nominal.clone());
        let (m, e) = (pid_margins(&p, &plant), pid_margins(&p, &exact));
        let (a, b) = (m.phase_margin().unwrap(), e.phase_margin().unwrap());
        assert!((a.value - b.value).abs() < 1e-3, "PM {} vs {}", a.value, b.value);
        assert!((a.w - b.w).abs() < 1e-4 * b.w, "crossover {} vs {}", a.w, b.w);
        assert!((m.ms().unwrap() - e.ms().unwrap()).abs() < 1e-4 * e.ms().unwrap());
        let (g, h) = (m.gain_margin().unwrap(), e.gain_margin().unwrap());
        assert!((g.value - h.value).abs() < 1e-4 * h.value, "GM {} vs {}", g.value, h.value);
        // The continuous response of the fine run: the plant's own P(j w) (nominal form: exact).
        for f in [2.0, 30.0, 400.0, 3000.0] {
            let w = 2.0 * PI * f;
            let (x, y) = (plant.continuous(w), exact.continuous(w));
            assert!((x - y).norm() < 1e-3 * y.norm(), "f = {f}: {x} vs {y}");
        }
    }

    #[test]
    fn a_flexible_mode_shows_in_the_measured_response_at_its_frequency() {
        // Rigid body plus a 1.5 kHz mode with damping 0.03 (two masses, the sensor on the first).
        let (m1, m2, c, kf) = (9.5, 0.5, 14.196, 33.2554);
        let mu = m1 * m2 / (m1 + m2);
        let w = 2.0 * PI * 1500.0;
        let (k, d) = (mu * w * w, 2.0 * 0.03 * w * mu);
        let model = StateSpace::from_rows(
            &[
                vec![0.0, 1.0, 0.0, 0.0],
                vec![-k / m1, -(c + d) / m1, k / m1, d / m1],
                vec![0.0, 0.0, 0.0, 1.0],
                vec![k / m2, d / m2, -k / m2, -d / m2],
            ],
            &[0.0, kf / m1, 0.0, 0.0],
            &[1.0, 0.0, 0.0, 0.0],
            0.0,
            "two masses",
        )
        .unwrap();
        let modes = measured(&model).modes();
        assert_eq!(modes.len(), 1, "{modes:?}");
        assert!((modes[0].frequency - 1500.0).abs() < 1e-3 * 1500.0, "{modes:?}");
        assert!((modes[0].damping.unwrap() - 0.03).abs() < 0.01 * 0.03, "{modes:?}");
        let exact =
            PlantResponse::linear("x".into(), model, "x".into(), 1e-3, StateSpace::nominal(-1.092, 3.9124));
        let lin = exact.modes();
        assert_eq!(lin.len(), 1);
        assert!(
            (lin[0].frequency - 1500.0).abs() < 1e-3 * 1500.0
                && (lin[0].damping.unwrap() - 0.03).abs() < 1e-3,
            "{lin:?}"
        );
    }
}
