//! Test fixtures shared by the controller tests: an exactly discretised double integrator
//! with viscous damping, a smooth scan reference and the closed loop with the one-sample
//! computational delay of `docs/model.md` §4.1.

use super::{Command, Controller, Sample};
use core::f64::consts::PI;

/// `p'' = a p' + b u + d(t)`, discretised exactly for a zero-order hold of `u` and `d` over
/// each sample period.
pub struct ZohPlant {
    /// Position [m] and velocity [m/s].
    pub p: f64,
    pub v: f64,
    b: f64,
    /// `e^(a T)`, `(e^(a T) - 1)/a`, `((e^(a T) - 1)/a - T)/a`.
    phi: f64,
    f1: f64,
    f2: f64,
}

impl ZohPlant {
    pub fn new(a: f64, b: f64, t: f64) -> Self {
        // Series of the ZOH integrals, exact to rounding for |a T| <= 0.01.
        let x = a * t;
        assert!(x.abs() <= 0.01);
        let f1 = t * (1.0 + x / 2.0 + x * x / 6.0 + x.powi(3) / 24.0 + x.powi(4) / 120.0 + x.powi(5) / 720.0);
        let f2 = t
            * t
            * (0.5 + x / 6.0 + x * x / 24.0 + x.powi(3) / 120.0 + x.powi(4) / 720.0 + x.powi(5) / 5040.0);
        ZohPlant { p: 0.0, v: 0.0, b, phi: x.exp(), f1, f2 }
    }

    /// Advances one sample period with the held current `u` and disturbance `d`.
    pub fn advance(&mut self, u: f64, d: f64) {
        let q = self.b * u + d;
        let p = self.p + self.f1 * self.v + self.f2 * q;
        self.v = self.phi * self.v + self.f1 * q;
        self.p = p;
    }
}

/// Duration of one 40 mm move of the reference.
pub const MOVE_TIME: f64 = 1.875 * 0.04 / 0.032;
/// Dwell before, between and after the moves.
pub const DWELL: f64 = 0.3;
/// Samples of [`reference`] at T = 1 ms: dwell, forward move, dwell, back move, dwell.
pub const SCAN_SAMPLES: usize = ((3.0 * DWELL + 2.0 * MOVE_TIME) * 1000.0) as usize;

/// 0 -> 40 mm -> 0 with fifth-order (minimum-jerk) moves peaking at 32 mm/s:
/// `(r, r', r'')` at time `t`.
pub fn reference(t: f64) -> (f64, f64, f64) {
    let length = 0.04;
    let (t1, t2, t3) = (DWELL, DWELL + MOVE_TIME, 2.0 * DWELL + MOVE_TIME);
    let polynomial = |tau: f64, sign: f64| {
        let tau = tau.clamp(0.0, 1.0);
        let r = length * (10.0 * tau.powi(3) - 15.0 * tau.powi(4) + 6.0 * tau.powi(5));
        let v = length / MOVE_TIME * (30.0 * tau.powi(2) - 60.0 * tau.powi(3) + 30.0 * tau.powi(4));
        let a = length / (MOVE_TIME * MOVE_TIME) * (60.0 * tau - 180.0 * tau.powi(2) + 120.0 * tau.powi(3));
        (r, sign * v, sign * a)
    };
    if t < t1 {
        (0.0, 0.0, 0.0)
    } else if t < t2 {
        polynomial((t - t1) / MOVE_TIME, 1.0)
    } else if t < t3 {
        (length, 0.0, 0.0)
    } else {
        let (r, v, a) = polynomial((t - t3) / MOVE_TIME, -1.0);
        (length - r, v, a)
    }
}

/// The plant the loop runs against.
#[derive(Debug, Clone, Copy)]
pub enum PlantCase {
    /// Exactly the controller's nominal model, no disturbance.
    Nominal,
    /// `A = A_bar (1 + 0.3)`, `B = B_bar (1 - 0.15)` (`docs/model.md` §2.2) and
    /// `d = -0.1 + 0.03 sin(2 pi t)` m/s^2 (a 1 N cable force on 10 kg, and Case 2).
    Perturbed,
}

/// What one closed-loop run produced.
#[derive(Debug, Clone)]
pub struct LoopResult {
    /// RMS and peak of the tracking error p - r [m] over the run.
    pub rms: f64,
    pub peak: f64,
    /// Every command, in sample order.
    pub commands: Vec<Command>,
}

/// Runs `controller` against the plant for [`SCAN_SAMPLES`] samples of T = 1 ms. The command
/// computed at sample k is applied during `[(k+1) T, (k+2) T)`.
pub fn run_loop<C: Controller>(controller: &mut C, case: PlantCase) -> LoopResult {
    let t = 1e-3;
    let (a_bar, b_bar) = (-1.092, 3.9124);
    let mut plant = match case {
        PlantCase::Nominal => ZohPlant::new(a_bar, b_bar, t),
        PlantCase::Perturbed => ZohPlant::new(a_bar * 1.3, b_bar * 0.85, t),
    };
    let mut applied = 0.0;
    let (mut sum_sq, mut peak) = (0.0, 0.0f64);
    let mut commands = Vec::with_capacity(SCAN_SAMPLES);
    for k in 0..SCAN_SAMPLES {
        let time = k as f64 * t;
        let (r, dr, ddr) = reference(time);
        let e = plant.p - r;
        sum_sq += e * e;
        peak = peak.max(e.abs());
        let s = Sample {
            position_measured: plant.p,
            reference_position: r,
            reference_velocity: dr,
            reference_acceleration: ddr,
        };
        let c = controller.step(&s).expect("the loop stays finite");
        commands.push(c);
        let d = match case {
            PlantCase::Nominal => 0.0,
            PlantCase::Perturbed => -0.1 + 0.03 * (2.0 * PI * time).sin(),
        };
        plant.advance(applied, d);
        applied = c.current;
    }
    LoopResult { rms: (sum_sq / SCAN_SAMPLES as f64).sqrt(), peak, commands }
}

/// A sample of the scan at index k (T = 1 ms) with a measured position offset by `error`.
pub fn scan_sample(k: usize, error: f64) -> Sample {
    let (r, dr, ddr) = reference(k as f64 * 1e-3);
    Sample {
        position_measured: r + error,
        reference_position: r,
        reference_velocity: dr,
        reference_acceleration: ddr,
    }
}

#[test]
fn zoh_plant_matches_the_closed_form() {
    // Constant input from rest: v(t) = q (e^(a t) - 1)/a, p(t) = q ((e^(a t) - 1)/a - t)/a.
    let (a, b, t) = (-1.092, 3.9124, 1e-3);
    let mut plant = ZohPlant::new(a, b, t);
    for _ in 0..1000 {
        plant.advance(0.5, 0.1);
    }
    let q = b * 0.5 + 0.1;
    let v = q * (a * 1.0f64).exp_m1() / a;
    let p = q * ((a * 1.0f64).exp_m1() / a - 1.0) / a;
    assert!((plant.v - v).abs() < 1e-13 && (plant.p - p).abs() < 1e-13, "{} {}", plant.v - v, plant.p - p);
}

#[test]
fn reference_is_continuous_and_peaks_at_32_mm_per_s() {
    let mut vmax = 0.0f64;
    let mut prev = reference(0.0);
    for k in 1..SCAN_SAMPLES {
        let now = reference(k as f64 * 1e-3);
        assert!((now.0 - prev.0).abs() < 4e-5 && (now.1 - prev.1).abs() < 1e-4);
        vmax = vmax.max(now.1.abs());
        prev = now;
    }
    assert!((vmax - 0.032).abs() < 1e-6, "{vmax}");
    assert!(reference((SCAN_SAMPLES - 1) as f64 * 1e-3).0.abs() < 1e-12);
}
