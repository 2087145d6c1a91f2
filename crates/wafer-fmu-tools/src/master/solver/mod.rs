//! The integrator behind a Model Exchange plant, as one small interface: the master's
//! Model Exchange stepping ([`super::me`]) hands a [`System`] (the FMU's derivatives
//! dx/dt = f(t, x) and event indicators z(t, x)) to a [`Solver`], which advances it one
//! accepted, error-controlled step at a time, never past a stop time, and stops at the
//! first sign change of an event indicator (located to the event instant). After every
//! event the master restarts it from the FMU's states ([`Solver::reset`]).
//!
//! The solver, in pure Rust, is [`Integrator`]: three one-step methods that keep their order
//! and their step size across the restarts (the controller's current is piecewise constant,
//! so a restart comes at every communication point where it changes):
//!
//! * [`dopri5`]: the explicit Dormand-Prince 5(4) pair, for non-stiff plants, with its
//!   continuous extension and Hairer's stiffness test;
//! * [`dop853`]: the explicit Dormand-Prince 8(5,3) pair, for non-stiff plants whose steps
//!   are bounded by accuracy far within each communication interval;
//! * [`radau5`]: the implicit Radau IIA method of order 5, for stiff plants, with its
//!   Jacobian from the FMU's directional derivatives (or differences), kept across steps
//!   and restarts while the Newton iteration converges fast.
//!
//! A run starts with DOPRI5; the method is chosen by measurement ([`Choice`]), in windows
//! of 100 communication intervals, by the evaluations per interval. When a window costs
//! DOPRI5 more than 28, the next window is tried with DOP853 and the cheaper order kept.
//! Once an explicit method's stiffness test fires (h |lambda| above its stability boundary
//! in 15 steps), the next window is tried with Radau IIA, kept only when it costs fewer
//! evaluations than the explicit method (a mildly stiff plant followed at a tight
//! tolerance is often cheaper explicit: its steps are bounded by accuracy anyway), and
//! while Radau IIA runs the explicit method is tried again from time to time. Each
//! controls the local error of each step in the root-mean-square norm
//!
//! ```text
//! || e || = sqrt(1/n sum_i (e_i / sc_i)^2),  sc_i = rtol max(|x_i|, |x1_i|) + atol nominal_i,
//! ```
//!
//! accepting a step when it is at most 1 (DOP853: its combined 5th/3rd-order estimate in
//! the same weights). Events: the indicators are evaluated at the end of
//! every accepted step; an indicator that changed sign (from non-zero to zero or to the
//! other sign) is located on the step's continuous extension by the Illinois variant of
//! regula falsi, to 100 eps (|t| + |h|), and the step ends at the side of the root where the
//! sign has changed (as CVODE does), with the state interpolated there.
//!
//! Hand-written rather than a crate (the measurements are in `docs/benchmarks.md`): the
//! master needs one accepted step at a time, a stop time landed on exactly, roots of the
//! FMU's indicators, and a restart that keeps the step size and the factorised Newton
//! matrices, all without allocating; SUNDIALS needs cmake and a C binding generator to build.

pub mod dop853;
pub mod dopri5;
pub mod radau5;

use crate::import::host::HostError;
use dop853::Dop853;
use dopri5::Dopri5;
use radau5::Radau5;

/// The continuous part of a Model Exchange FMU, as the solver sees it.
pub trait System {
    /// dx/dt at (t, x).
    fn derivatives(&mut self, t: f64, x: &[f64], dx: &mut [f64]) -> Result<(), HostError>;
    /// The event indicators at (t, x); a sign change between two points is a state event.
    fn indicators(&mut self, t: f64, x: &[f64], z: &mut [f64]) -> Result<(), HostError>;
    /// The Jacobian df/dx at (t, x) into `jac` (row-major, n x n), when the system can give
    /// it exactly; false (the default) lets the solver take differences of `derivatives`.
    fn jacobian(&mut self, t: f64, x: &[f64], jac: &mut [f64]) -> Result<bool, HostError> {
        let _ = (t, x, jac);
        Ok(false)
    }
}

/// Where one solver step ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reached {
    /// The time reached (at most the stop time).
    pub t: f64,
    /// An event indicator changed sign: `t` is its root, the state event's instant.
    pub root: bool,
}

/// Relative and absolute tolerances of the error control: the local error of each state
/// x_i is kept below `rtol |x_i| + atol nominal_i`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    pub rtol: f64,
    pub atol: f64,
}

impl Tolerances {
    /// rtol 1e-11, atol 1e-13: the Model Exchange plant follows the co-simulation plant
    /// (DOPRI5 at 1e-13 m) to 7e-16 m over the whole scan (PID, SMC).
    pub const DEFAULT: Tolerances = Tolerances { rtol: 1e-11, atol: 1e-13 };
}

impl Default for Tolerances {
    /// [`Tolerances::DEFAULT`].
    fn default() -> Self {
        Tolerances::DEFAULT
    }
}

impl Tolerances {
    /// Checks both: finite, greater than 0, rtol less than 1.
    pub fn new(rtol: f64, atol: f64) -> Result<Self, String> {
        if !(rtol.is_finite() && rtol > 0.0 && rtol < 1.0) {
            return Err(format!(
                "--plant-rtol {}: expected a finite number greater than 0 and less than 1",
                wafer_core::shown::Exact(rtol)
            ));
        }
        if !(atol.is_finite() && atol > 0.0) {
            return Err(format!(
                "--plant-atol {}: expected a finite number greater than 0",
                wafer_core::shown::Exact(atol)
            ));
        }
        Ok(Tolerances { rtol, atol })
    }
}

/// What an integrator has done since it was made.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Work {
    /// Evaluations of the derivatives.
    pub evaluations: u64,
    /// Accepted steps.
    pub steps: u64,
    /// Rejected trial steps (error test or Newton failure).
    pub rejected: u64,
    /// Evaluations of the Jacobian (Radau IIA).
    pub jacobians: u64,
    /// Factorisations of the Newton matrices (Radau IIA).
    pub factorizations: u64,
    /// Evaluations of the event indicators.
    pub indicator_evaluations: u64,
    /// Restarts (after events).
    pub restarts: u64,
    /// Steps taken by DOP853.
    pub dop853_steps: u64,
    /// Steps taken by Radau IIA (the rest by DOPRI5 and DOP853).
    pub implicit_steps: u64,
}

/// An error-controlled integrator with root finding.
pub trait Solver {
    /// The method, for messages (e.g. "DOPRI5 / DOP853 / Radau IIA").
    fn name(&self) -> &'static str;
    /// Starts (or restarts, after an event) at time `t` from state `x`; `nominal` scales
    /// the absolute tolerance of each state.
    fn reset(&mut self, t: f64, x: &[f64], nominal: &[f64]) -> Result<(), HostError>;
    /// One accepted step towards `stop`, never past it; `x` is the state at the time
    /// reached. Stops earlier at a root of the event indicators.
    fn step(&mut self, system: &mut dyn System, stop: f64, x: &mut [f64]) -> Result<Reached, HostError>;
    /// What it has done so far.
    fn work(&self) -> Work;
}

/// The name of [`default_solver`]'s method.
pub const DEFAULT_SOLVER: &str = "DOPRI5 / DOP853 / Radau IIA";

/// The solver the master integrates Model Exchange plants with, for `nx` states and `nz`
/// event indicators.
pub fn default_solver(nx: usize, nz: usize, tolerances: Tolerances) -> Result<Box<dyn Solver>, HostError> {
    Ok(Box::new(Integrator::new(nx, nz, tolerances)?))
}

/// The root-mean-square norm of `n` values.
fn norm(n: usize, value: impl Fn(usize) -> f64) -> f64 {
    let mut s = 0.0;
    for i in 0..n {
        let v = value(i);
        s += v * v;
    }
    (s / n as f64).sqrt()
}

/// The error weights sc_i = rtol max(|x_i|, |x1_i|) + atol nominal_i.
pub(crate) struct Scale {
    rtol: f64,
    atol: Vec<f64>,
    nominal: Vec<f64>,
    sc: Vec<f64>,
}

impl Scale {
    fn new(n: usize, tolerances: Tolerances) -> Self {
        Scale {
            rtol: tolerances.rtol,
            atol: vec![tolerances.atol; n],
            nominal: vec![1.0; n],
            sc: vec![1.0; n],
        }
    }

    fn set_nominal(&mut self, nominal: &[f64], atol: f64) {
        for (i, a) in self.atol.iter_mut().enumerate() {
            let n = nominal.get(i).copied().unwrap_or(1.0);
            let n = if n.is_finite() && n > 0.0 { n } else { 1.0 };
            self.nominal[i] = n;
            *a = atol * n;
        }
    }

    fn update(&mut self, x0: &[f64], x1: &[f64]) {
        for i in 0..self.sc.len() {
            self.sc[i] = self.rtol * x0[i].abs().max(x1[i].abs()) + self.atol[i];
        }
    }

    fn get(&self, i: usize) -> f64 {
        self.sc[i]
    }

    fn nominal(&self) -> &[f64] {
        &self.nominal
    }
}

/// What a method's step starts from and leaves: from (t, x) with f = f(t, x), at most
/// `h_max` (landing on it when the proposal `h` reaches it); afterwards `x`, `f` are the
/// new point and its derivative and `h` the next proposal.
pub(crate) struct Stepping<'a> {
    t: f64,
    x: &'a mut [f64],
    f: &'a mut [f64],
    h: &'a mut f64,
    h_max: f64,
    scale: &'a mut Scale,
    work: &'a mut Work,
}

/// What an explicit method's stiffness test found after a step.
pub(crate) enum Stiffness {
    Unknown,
    Stiff,
}

/// Hairer's stiffness test of an explicit pair (Hairer, Wanner, *Solving ODEs II*, IV.2):
/// h |lambda| ~ h ||f(t + h, x_1) - f(t + h, x_s)|| / ||x_1 - x_s|| from two points at the
/// step's end (the solution and the last stage's point); a step above the method's
/// stability boundary along the negative axis is stiff, and 15 stiff steps without 6
/// non-stiff ones in a row between mark the system stiff.
#[derive(Debug, Default)]
pub(crate) struct StiffnessTest {
    stiff_steps: u32,
    nonstiff_steps: u32,
}

impl StiffnessTest {
    /// Records an accepted step of size `step` with the derivatives `k1`, `ks` at the points
    /// `x1`, `xs`; `boundary` is the method's stability boundary.
    fn record(
        &mut self,
        step: f64,
        (k1, ks): (&[f64], &[f64]),
        (x1, xs): (&[f64], &[f64]),
        boundary: f64,
    ) -> Stiffness {
        let (mut num, mut den) = (0.0, 0.0);
        for m in 0..x1.len() {
            num += (k1[m] - ks[m]).powi(2);
            den += (x1[m] - xs[m]).powi(2);
        }
        if den > 0.0 && step * (num / den).sqrt() > boundary {
            self.nonstiff_steps = 0;
            self.stiff_steps += 1;
            if self.stiff_steps >= 15 {
                return Stiffness::Stiff;
            }
        } else {
            self.nonstiff_steps += 1;
            if self.nonstiff_steps >= 6 {
                self.stiff_steps = 0;
            }
        }
        Stiffness::Unknown
    }
}

/// `out = x + step * sum_j a_j k_j`: an explicit method's stage point or solution (the sum
/// in the order of j; zero coefficients skipped).
fn combine(k: &[Vec<f64>], a: &[f64], x: &[f64], step: f64, out: &mut [f64]) {
    for (m, (o, xm)) in out.iter_mut().zip(x).enumerate() {
        let mut s = 0.0;
        for (kj, &aj) in k.iter().zip(a) {
            if aj != 0.0 {
                s += aj * kj[m];
            }
        }
        *o = xm + step * s;
    }
}

/// The trial step from t for the proposal `h` within `h_max`: (step, lands on t + h_max).
/// A proposal within 1 % of the rest is stretched to it.
fn trial(t: f64, h: f64, h_max: f64) -> Result<(f64, bool), HostError> {
    if h * 1.01 >= h_max {
        return Ok((h_max, true));
    }
    // Ten units in the last place of t: below that, t + h cannot be told from t.
    let min = 10.0 * (t.abs() * f64::EPSILON).max(f64::MIN_POSITIVE);
    if !(h > min) {
        return Err(HostError(format!(
            "{DEFAULT_SOLVER}: the step size {h:e} s at t = {t} s is below the resolution of t \
             (the tolerances cannot be met, or the derivatives are not smooth here)"
        )));
    }
    Ok((h, false))
}

/// Which method takes the steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Method {
    Dopri5,
    Dop853,
    Radau5,
}

/// Steps that land on the stop time (communication points, time events) per window of
/// the method's choice ([`Choice`]).
const WINDOW: u64 = 100;
/// DOPRI5's evaluations per landing at or below which the higher order is not tried: up to
/// 4 steps per communication interval (the project's plant: about 5 evaluations per landing
/// over a scan with PID, 9 with FOSTA), DOPRI5 is the cheaper.
const PROBE_ABOVE: f64 = 28.0;
/// The landings of a window after which its evaluations per landing stand for the method
/// when a try begins before the window is complete.
const PARTIAL_WINDOW: u64 = 10;
/// The wait after the first try of a kind, and the longest wait between two, in windows.
const FIRST_WAIT: u32 = 8;
const MAX_WAIT: u32 = 64;

/// The factor by which a window of the method in use (explicit or implicit) may cost more
/// than the other kind's last window before the other is tried, whatever the wait.
const FALL_BACK: f64 = 2.0;

/// The two kinds of try: the explicit order, and explicit against implicit.
const ORDER: usize = 0;
const IMPLICIT: usize = 1;

/// The method chosen by measurement, in windows of [`WINDOW`] landings, a method's cost
/// being the evaluations per landing of its last window:
///
/// * the explicit order: a run starts with DOPRI5; once a window costs it more than
///   [`PROBE_ABOVE`] evaluations per landing, the next window is tried with DOP853, and the
///   order of the cheaper of the two windows is kept;
/// * explicit or implicit: once an explicit method's stiffness test fires, the next window
///   is tried with Radau IIA (the explicit method's cost taken from its window so far, if
///   it has [`PARTIAL_WINDOW`] landings; else the explicit method's window follows), and
///   Radau IIA is kept when it costs fewer evaluations per landing (its linear algebra
///   comes on top: a tie goes to the explicit method); while it runs, the explicit method
///   is tried again the same way.
///
/// A window of the method in use, explicit or implicit, that has spent [`FALL_BACK`] times
/// the other kind's last window is followed by a try of the other at once (the plant's
/// behaviour has changed). A try that spends more evaluations than the method it is
/// compared with spends on a whole window ends there, and loses (an explicit method on a stiff plant would take
/// thousands of steps per landing). After each try of a kind the wait before the next one
/// of that kind doubles ([`FIRST_WAIT`], twice that ... [`MAX_WAIT`] windows), so that a
/// plant whose cost changes is followed and one whose methods cost alike does not switch
/// at every window.
#[derive(Debug, Clone, Copy)]
struct Choice {
    /// The evaluations at the window's start, and its landings so far.
    start: u64,
    landings: u64,
    /// The last window's evaluations per landing of DOPRI5, DOP853 and Radau IIA.
    cost: [f64; 3],
    /// The window under way is a try of its method against this one.
    trying: Option<Method>,
    /// Windows to go before the next try of each kind, and the wait after the next.
    wait: [u32; 2],
    backoff: [u32; 2],
    /// The explicit order in use, or last used.
    explicit: Method,
}

impl Choice {
    fn new() -> Self {
        Choice {
            start: 0,
            landings: 0,
            cost: [f64::NAN; 3],
            trying: None,
            wait: [0; 2],
            backoff: [FIRST_WAIT; 2],
            explicit: Method::Dopri5,
        }
    }

    fn begin_window(&mut self, evaluations: u64) {
        (self.start, self.landings) = (evaluations, 0);
    }

    /// Explicit or implicit: the other kind, when the window of `method` under way has spent
    /// [`FALL_BACK`] times the other's last window.
    fn costlier_than(&self, method: Method, spent: f64) -> Option<Method> {
        let other = if method == Method::Radau5 { self.explicit } else { Method::Radau5 };
        (spent > FALL_BACK * self.cost[other as usize] * WINDOW as f64).then_some(other)
    }

    /// The try of `method` against `against` ends: `method` when `keep`, else `against`.
    fn end_try(&mut self, method: Method, against: Method, keep: bool, evaluations: u64) -> Method {
        let kind = if method == Method::Radau5 || against == Method::Radau5 { IMPLICIT } else { ORDER };
        self.trying = None;
        self.wait[kind] = self.backoff[kind];
        self.backoff[kind] = (2 * self.backoff[kind]).min(MAX_WAIT);
        self.begin_window(evaluations);
        let next = if keep { method } else { against };
        if next != Method::Radau5 {
            self.explicit = next;
        }
        next
    }

    /// After a step of `method` that `landed` on the stop time, with `evaluations` so far
    /// and whether an explicit method's stiffness test fired: the method of the next step.
    fn next(&mut self, method: Method, landed: bool, evaluations: u64, stiff: bool) -> Method {
        let spent = (evaluations - self.start) as f64;
        let landings = self.landings + u64::from(landed);
        if let Some(against) = self.trying {
            // A try that has spent a whole window of the other (no limit before the other
            // has a cost): lost.
            if spent > self.cost[against as usize] * WINDOW as f64 {
                self.cost[method as usize] = spent / landings.max(1) as f64;
                return self.end_try(method, against, false, evaluations);
            }
        } else if let Some(other) = self.costlier_than(method, spent) {
            // The plant has changed: the other is tried at once.
            self.cost[method as usize] = spent / landings.max(1) as f64;
            self.trying = Some(method);
            self.begin_window(evaluations);
            return other;
        } else if stiff && method != Method::Radau5 && self.wait[IMPLICIT] == 0 {
            if landings >= PARTIAL_WINDOW {
                self.cost[method as usize] = spent / landings as f64;
            }
            self.explicit = method;
            self.trying = Some(method);
            self.begin_window(evaluations);
            return Method::Radau5;
        }
        if !landed {
            return method;
        }
        self.landings = landings;
        if landings < WINDOW {
            return method;
        }
        self.cost[method as usize] = spent / landings as f64;
        self.begin_window(evaluations);
        if let Some(against) = self.trying {
            let (mine, theirs) = (self.cost[method as usize], self.cost[against as usize]);
            if theirs.is_nan() {
                // Nothing to compare with yet: a window of the other, tried against this one.
                self.trying = Some(method);
                return against;
            }
            // Ties go to the explicit method, and between the orders to the one tried against.
            let keep = if against == Method::Radau5 { mine <= theirs } else { mine < theirs };
            return self.end_try(method, against, keep, evaluations);
        }
        self.wait[IMPLICIT] = self.wait[IMPLICIT].saturating_sub(1);
        if method == Method::Radau5 {
            if self.wait[IMPLICIT] > 0 {
                return method;
            }
            self.trying = Some(method);
            return self.explicit;
        }
        if self.wait[ORDER] > 0 {
            self.wait[ORDER] -= 1;
            return method;
        }
        if method == Method::Dopri5 && !(self.cost[Method::Dopri5 as usize] > PROBE_ABOVE) {
            return method;
        }
        self.trying = Some(method);
        let other = if method == Method::Dop853 { Method::Dopri5 } else { Method::Dop853 };
        self.explicit = other;
        other
    }
}

/// DOPRI5, DOP853 or Radau IIA, chosen by measurement ([`Choice`]); roots of
/// the event indicators on the step's continuous extension.
pub struct Integrator {
    nx: usize,
    nz: usize,
    tolerances: Tolerances,
    scale: Scale,
    method: Method,
    dopri5: Dopri5,
    dop853: Dop853,
    radau5: Radau5,
    choice: Choice,
    /// The current point, its derivative and indicators.
    t: f64,
    x: Vec<f64>,
    f: Vec<f64>,
    z: Vec<f64>,
    /// f and z are to be evaluated at the current point (after a reset).
    fresh: bool,
    started: bool,
    /// The next step's proposal.
    h: f64,
    /// The start of the last accepted step (for the interpolation).
    t_old: f64,
    x_old: Vec<f64>,
    /// Scratch: the indicators at the end of a step and at a trial point, a trial state.
    z_new: Vec<f64>,
    z_try: Vec<f64>,
    z_lo: Vec<f64>,
    z_hi: Vec<f64>,
    x_try: Vec<f64>,
    work: Work,
}

/// At most this many trials to locate a root (the bracket shrinks by 5 % or more each).
const MAX_ROOT_ITERATIONS: usize = 2000;

impl Integrator {
    /// An integrator for `nx` states (at least 1) and `nz` event indicators.
    pub fn new(nx: usize, nz: usize, tolerances: Tolerances) -> Result<Self, HostError> {
        if nx == 0 {
            return Err(HostError(format!("{DEFAULT_SOLVER}: no continuous states to integrate")));
        }
        let v = |n: usize| vec![0.0; n];
        Ok(Integrator {
            nx,
            nz,
            tolerances,
            scale: Scale::new(nx, tolerances),
            method: Method::Dopri5,
            dopri5: Dopri5::new(nx),
            dop853: Dop853::new(nx),
            radau5: Radau5::new(nx, tolerances.rtol),
            choice: Choice::new(),
            t: 0.0,
            x: v(nx),
            f: v(nx),
            z: v(nz),
            fresh: true,
            started: false,
            h: 0.0,
            t_old: 0.0,
            x_old: v(nx),
            z_new: v(nz),
            z_try: v(nz),
            z_lo: v(nz),
            z_hi: v(nz),
            x_try: v(nx),
            work: Work::default(),
        })
    }

    /// Whether the run has gone over to Radau IIA.
    pub fn is_implicit(&self) -> bool {
        self.method == Method::Radau5
    }

    /// Hairer's starting step (Solving ODEs I, II.4) for a method of order 5.
    fn initial_step(&mut self, system: &mut dyn System, h_max: f64) -> Result<f64, HostError> {
        let n = self.nx;
        self.scale.update(&self.x, &self.x);
        let d0 = norm(n, |i| self.x[i] / self.scale.get(i));
        let d1 = norm(n, |i| self.f[i] / self.scale.get(i));
        let h0 = if d0 < 1e-5 || d1 < 1e-5 { 1e-6 } else { 0.01 * d0 / d1 };
        let h0 = h0.min(h_max);
        for i in 0..n {
            self.x_try[i] = self.x[i] + h0 * self.f[i];
        }
        system.derivatives(self.t + h0, &self.x_try, &mut self.x_old)?;
        self.work.evaluations += 1;
        let d2 = norm(n, |i| (self.x_old[i] - self.f[i]) / self.scale.get(i)) / h0;
        let h1 = if d1.max(d2) <= 1e-15 { (h0 * 1e-3).max(1e-6) } else { (0.01 / d1.max(d2)).powf(0.2) };
        Ok((100.0 * h0).min(h1).min(h_max))
    }

    /// The state at `t` in the last accepted step [t_old, t1], into `out`.
    fn interpolate(&self, t: f64, t1: f64, out: &mut [f64]) {
        if t == t1 {
            out.copy_from_slice(&self.x);
            return;
        }
        let theta = (t - self.t_old) / (t1 - self.t_old);
        match self.method {
            Method::Dopri5 => self.dopri5.interpolate(&self.x_old, theta, out),
            Method::Dop853 => self.dop853.interpolate(&self.x_old, theta, out),
            Method::Radau5 => self.radau5.interpolate(&self.x_old, theta, out),
        }
    }

    /// Whether indicator values `a` then `b` are a crossing: from non-zero to zero or to
    /// the other sign.
    fn crosses(a: f64, b: f64) -> bool {
        a != 0.0 && (b == 0.0 || (a < 0.0) != (b < 0.0))
    }

    /// The first root of the indicators in the last accepted step [t_old, t1] (z at t_old in
    /// `self.z`, at t1 in `self.z_new`), by the Illinois method on the continuous extension:
    /// the secant of the component whose crossing comes first, the weight of an end kept
    /// twice in a row halved (doubled for the other), each trial at least 5 % of the bracket
    /// from its ends.
    fn locate(&mut self, system: &mut dyn System, t1: f64) -> Result<f64, HostError> {
        if self.method == Method::Dop853 {
            self.dop853.prepare(system, self.t_old, &self.x_old, &mut self.work)?;
        }
        let (mut lo, mut hi) = (self.t_old, t1);
        let tol = 100.0 * f64::EPSILON * (t1.abs() + (t1 - self.t_old).abs());
        self.z_lo.copy_from_slice(&self.z);
        self.z_hi.copy_from_slice(&self.z_new);
        let mut alpha = 1.0;
        // Which end the last trial replaced: 1 the upper, -1 the lower.
        let mut last = 0i8;
        for _ in 0..MAX_ROOT_ITERATIONS {
            if hi - lo <= tol {
                break;
            }
            let mut tm = hi;
            for i in 0..self.nz {
                let (a, b) = (self.z_lo[i], self.z_hi[i]);
                if Self::crosses(a, b) {
                    tm = tm.min(hi - (hi - lo) * b / (b - alpha * a));
                }
            }
            let margin = (0.05 * (hi - lo)).max(0.5 * tol);
            let tm = tm.clamp(lo + margin, hi - margin);
            let mut at = std::mem::take(&mut self.x_try);
            self.interpolate(tm, t1, &mut at);
            let evaluated = system.indicators(tm, &at, &mut self.z_try);
            self.x_try = at;
            evaluated?;
            self.work.indicator_evaluations += 1;
            if (0..self.nz).any(|i| Self::crosses(self.z_lo[i], self.z_try[i])) {
                hi = tm;
                self.z_hi.copy_from_slice(&self.z_try);
                alpha = if last == 1 { alpha * 0.5 } else { 1.0 };
                last = 1;
            } else {
                lo = tm;
                for i in 0..self.nz {
                    if self.z_try[i] != 0.0 {
                        self.z_lo[i] = self.z_try[i];
                    }
                }
                alpha = if last == -1 { alpha * 2.0 } else { 1.0 };
                last = -1;
            }
        }
        Ok(hi)
    }
}

impl Solver for Integrator {
    fn name(&self) -> &'static str {
        DEFAULT_SOLVER
    }

    fn reset(&mut self, t: f64, x: &[f64], nominal: &[f64]) -> Result<(), HostError> {
        if x.len() != self.nx {
            return Err(HostError(format!(
                "{DEFAULT_SOLVER}: {} states given to an integrator of {}",
                x.len(),
                self.nx
            )));
        }
        self.t = t;
        self.x.copy_from_slice(x);
        self.scale.set_nominal(nominal, self.tolerances.atol);
        self.fresh = true;
        if self.started {
            self.work.restarts += 1;
        }
        self.started = true;
        self.radau5.restart();
        Ok(())
    }

    fn step(&mut self, system: &mut dyn System, stop: f64, x: &mut [f64]) -> Result<Reached, HostError> {
        let h_max = stop - self.t;
        if !(h_max > 0.0) {
            return Err(HostError(format!(
                "{DEFAULT_SOLVER}: the stop time {stop} s is not after the time reached, {} s",
                self.t
            )));
        }
        if self.fresh {
            system.derivatives(self.t, &self.x, &mut self.f)?;
            self.work.evaluations += 1;
            if self.nz > 0 {
                system.indicators(self.t, &self.x, &mut self.z)?;
                self.work.indicator_evaluations += 1;
            }
            if self.h == 0.0 {
                self.h = self.initial_step(system, h_max)?;
            }
            self.fresh = false;
        }
        self.t_old = self.t;
        self.x_old.copy_from_slice(&self.x);
        // The step's continuous extension is the method's that took it; a switch applies
        // from the next step.
        match self.method {
            Method::Dopri5 => {}
            Method::Dop853 => self.work.dop853_steps += 1,
            Method::Radau5 => self.work.implicit_steps += 1,
        }
        let stepping = Stepping {
            t: self.t,
            x: &mut self.x,
            f: &mut self.f,
            h: &mut self.h,
            h_max,
            scale: &mut self.scale,
            work: &mut self.work,
        };
        let (taken, stiffness) = match self.method {
            Method::Dopri5 => self.dopri5.step(system, stepping)?,
            Method::Dop853 => self.dop853.step(system, stepping)?,
            Method::Radau5 => (self.radau5.step(system, stepping)?, Stiffness::Unknown),
        };
        let stiff = matches!(stiffness, Stiffness::Stiff);
        let next = self.choice.next(self.method, taken >= h_max, self.work.evaluations, stiff);
        if next == Method::Radau5 && self.method != Method::Radau5 {
            // Its prediction of the stages is of its own last step, long ago.
            self.radau5.restart();
        }
        // A step that reaches the stop time lands on it exactly.
        let t1 = if taken >= h_max { stop } else { self.t + taken };
        if !self.x.iter().all(|v| v.is_finite()) {
            return Err(HostError(format!(
                "{DEFAULT_SOLVER}: the state {:?} at t = {t1} s is not finite",
                self.x
            )));
        }
        let mut reached = Reached { t: t1, root: false };
        if self.nz > 0 {
            system.indicators(t1, &self.x, &mut self.z_new)?;
            self.work.indicator_evaluations += 1;
            if (0..self.nz).any(|i| Self::crosses(self.z[i], self.z_new[i])) {
                let root = self.locate(system, t1)?;
                if root < t1 {
                    let mut at = std::mem::take(&mut self.x_try);
                    self.interpolate(root, t1, &mut at);
                    self.x.copy_from_slice(&at);
                    self.x_try = at;
                }
                // Continued from the root (the master restarts there after the event).
                self.fresh = true;
                self.radau5.restart();
                reached = Reached { t: root, root: true };
            } else {
                // An indicator at zero keeps its last non-zero sign.
                for i in 0..self.nz {
                    if self.z_new[i] != 0.0 {
                        self.z[i] = self.z_new[i];
                    }
                }
            }
        }
        self.method = next;
        self.t = reached.t;
        x.copy_from_slice(&self.x);
        Ok(reached)
    }

    fn work(&self) -> Work {
        self.work
    }
}

#[cfg(test)]
mod tests;
