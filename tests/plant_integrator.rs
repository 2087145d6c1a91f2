//! The plant's integrator against a reference solution, over the whole scan, fed the
//! current that each controller produces in the closed loop (Case 1 and Case 2); the
//! independence of the result from how a master cuts time into steps; bit-identical
//! results whatever the master's float representation of the communication points.
//!
//! `cargo test --release --test plant_integrator -- --nocapture` prints the errors (about
//! 20 s in release: the reference is RK4 at 1e-6 s, 2.7e7 evaluations per run).

use wafer_fmu::fmi2::model::Model;
use wafer_fmu::models::{wafer_stage_plant, wafer_stage_testbed};
use wafer_fmu::models::{PlantModel, TestbedModel};
use wafer_fmu::plant::{Integrator, Plant, PlantParams};

const T: f64 = 1e-3;
/// The error budget of the default integrator over the scan [m].
const BUDGET: f64 = 1e-11;
/// The bound on the difference between two cuts of time into steps [m] (each within the
/// budget of the same reference).
const CUT_BOUND: f64 = 2.0 * BUDGET;
const ALGORITHMS: [(&str, i32); 4] = [("PID", 1), ("SMC", 2), ("FOSTA", 3), ("ANN_FSA", 4)];
const CASES: [(&str, f64); 2] = [("Case 1", 0.0), ("Case 2", 0.03)];

/// The controller's current over each 1 ms step of the closed loop (the testbed model, the
/// native loop of the three components), and the loop's true positions at the points.
fn closed_loop(algorithm: i32, disturbance: f64) -> (Vec<f64>, Vec<f64>) {
    let mut v = wafer_stage_testbed::Vars::default();
    v.controller_algorithm = algorithm;
    v.plant_disturbance_amplitude = disturbance;
    let mut m = TestbedModel::initialize(&mut v, 0.0, &mut Vec::new()).unwrap();
    let n = (6.796 / T).round() as usize;
    let (mut u, mut p) = (Vec::with_capacity(n), vec![v.position]);
    for k in 0..n {
        u.push(v.current);
        assert_eq!(m.do_step(&mut v, k as f64 * T, T).unwrap(), None);
        p.push(v.position);
    }
    (u, p)
}

fn params(disturbance: f64) -> PlantParams {
    PlantParams { disturbance_amplitude: disturbance, ..Default::default() }
}

/// The equation of motion written out term by term (every term, libm throughout).
fn acceleration(p: &PlantParams, i: f64, t: f64, pos: f64, vel: f64) -> f64 {
    let i = i.clamp(-p.current_limit, p.current_limit);
    let k = 2.0 * std::f64::consts::PI / p.magnet_pitch;
    let ripple = p.cogging_force * (k * pos).sin()
        + p.ripple_factor * p.force_constant * i * (2.0 * k * pos + 0.7).sin();
    let cable = p.cable_force + p.cable_stiffness * pos;
    let friction = p.viscous_friction * vel + p.coulomb_friction * (vel / p.coulomb_velocity).tanh();
    let d = p.disturbance_amplitude * (2.0 * std::f64::consts::PI * p.disturbance_frequency * t).sin();
    (p.force_constant * i - friction - ripple - cable) / p.mass + d
}

/// Kahan-compensated accumulator.
#[derive(Clone, Copy)]
struct Sum(f64, f64);

impl Sum {
    fn add(&mut self, x: f64) {
        let y = x - self.1;
        let t = self.0 + y;
        self.1 = (t - self.0) - y;
        self.0 = t;
    }
}

/// The reference: RK4 with `n` substeps per 1 ms step, the state summed with compensation.
/// Positions at the points.
fn reference(p: &PlantParams, u: &[f64], n: usize) -> Vec<f64> {
    let h = T / n as f64;
    let (mut pos, mut vel) = (Sum(0.0, 0.0), Sum(0.0, 0.0));
    let mut out = vec![0.0];
    for (k, &i) in u.iter().enumerate() {
        let tk = k as f64 * T;
        for j in 0..n {
            let t = tk + j as f64 * h;
            let (x, v) = (pos.0, vel.0);
            let a1 = acceleration(p, i, t, x, v);
            let (x2, v2) = (x + 0.5 * h * v, v + 0.5 * h * a1);
            let a2 = acceleration(p, i, t + 0.5 * h, x2, v2);
            let (x3, v3) = (x + 0.5 * h * v2, v + 0.5 * h * a2);
            let a3 = acceleration(p, i, t + 0.5 * h, x3, v3);
            let (x4, v4) = (x + h * v3, v + h * a3);
            let a4 = acceleration(p, i, t + h, x4, v4);
            pos.add((v + 2.0 * v2 + 2.0 * v3 + v4) * (h / 6.0));
            vel.add((a1 + 2.0 * a2 + 2.0 * a3 + a4) * (h / 6.0));
        }
        out.push(pos.0);
    }
    out
}

/// The plant fed `u`, one `advance_to` per 1 ms step: positions at the points and the
/// number of steps.
fn integrate(p: PlantParams, u: &[f64]) -> (Vec<f64>, u64) {
    let mut plant = Plant::new(p, 0.0).unwrap();
    let mut out = vec![plant.position()];
    for (k, &i) in u.iter().enumerate() {
        plant.set_inputs(i, 0.0);
        plant.advance_to((k + 1) as f64 * T);
        out.push(plant.position());
    }
    (out, plant.work().steps)
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

#[test]
fn the_position_stays_within_the_budget_of_the_reference_over_the_scan() {
    println!("| algorithm | case | DOPRI5 max error [m] | steps | rejected | RK4 0.1 ms max error [m] |");
    println!("| --- | --- | --- | --- | --- | --- |");
    let mut worst: f64 = 0.0;
    for (case, a_d) in CASES {
        for (name, alg) in ALGORITHMS {
            let (u, loop_positions) = closed_loop(alg, a_d);
            let p = params(a_d);
            let reference = reference(&p, &u, 1000);
            let mut plant = Plant::new(p, 0.0).unwrap();
            let mut dopri = vec![plant.position()];
            for (k, &i) in u.iter().enumerate() {
                plant.set_inputs(i, 0.0);
                plant.advance_to((k + 1) as f64 * T);
                dopri.push(plant.position());
            }
            // The plant alone, fed the loop's current, is the loop's plant.
            assert_eq!(dopri, loop_positions, "{name} {case}: the plant alone differs from the loop's");
            let w = plant.work();
            let (rk4, _) = integrate(PlantParams { integrator: Integrator::Rk4, ..p }, &u);
            let e = max_diff(&dopri, &reference);
            let e_rk4 = max_diff(&rk4, &reference);
            println!("| {name} | {case} | {e:.2e} | {} | {} | {e_rk4:.2e} |", w.steps, w.rejected);
            assert!(e <= BUDGET, "{name} {case}: DOPRI5 is {e:e} m from the reference (budget {BUDGET:e} m)");
            // The predictive step control: at most one rejection per 8 accepted steps
            // (measured: 2-10 %; the plain controller was rejected at 18 % with ANN-FSA).
            assert!(8 * w.rejected <= w.steps, "{name} {case}: {} rejected of {} steps", w.rejected, w.steps);
            worst = worst.max(e);
            if alg == 4 && a_d != 0.0 {
                // The reference's own error: RK4 at 2e-6 s is about 16 times further off.
                let coarse = reference_error(&p, &u, &reference);
                println!("reference (RK4 at 1e-6 s): error about {coarse:.1e} m");
                assert!(coarse < 0.05 * BUDGET, "the reference is not accurate enough: {coarse:e} m");
            }
        }
    }
    println!("worst DOPRI5 error over the algorithms and cases: {worst:.2e} m");
}

/// Richardson estimate of the reference's error from RK4 at twice its step.
fn reference_error(p: &PlantParams, u: &[f64], fine: &[f64]) -> f64 {
    max_diff(&reference(p, u, 500), fine) / 15.0
}

/// The current trace held over 6 ms pieces (a common multiple of the cuts below), so that
/// every cut sees the same input.
fn piecewise(u: &[f64]) -> Vec<f64> {
    u.iter().step_by(6).copied().collect()
}

/// The plant model (the FMU binding) fed `pieces` (held 6 ms each) with the communication
/// steps `cut` (in units of 0.1 ms, each within one piece): the position at each piece's end.
fn run_cut(p: PlantParams, pieces: &[f64], cut: &mut dyn FnMut(u32) -> u32) -> Vec<f64> {
    let mut v = plant_vars(p);
    let mut m = PlantModel::initialize(&mut v, 0.0, &mut Vec::new()).unwrap();
    let mut out = vec![v.position];
    let mut n: u32 = 0; // time in units of 0.1 ms
    for &i in pieces {
        v.current = i;
        let end = n + 60;
        while n < end {
            let s = cut(end - n).min(end - n);
            m.do_step(&mut v, f64::from(n) * 1e-4, f64::from(s) * 1e-4).unwrap();
            n += s;
        }
        out.push(v.position);
    }
    out
}

fn plant_vars(p: PlantParams) -> wafer_stage_plant::Vars {
    let mut v = wafer_stage_plant::Vars::default();
    v.disturbance_amplitude = p.disturbance_amplitude;
    v.integrator = p.integrator as i32;
    v
}

#[test]
fn the_position_does_not_depend_on_how_time_is_cut_into_steps() {
    let mut worst: f64 = 0.0;
    for (case, a_d) in CASES {
        for (name, alg) in ALGORITHMS {
            let (u, _) = closed_loop(alg, a_d);
            let pieces = piecewise(&u);
            let p = params(a_d);
            let base = run_cut(p, &pieces, &mut |_| 10);
            let mut state = 0x2545_f491_4f6c_dd1d_u64 ^ alg as u64;
            let mut random = move |_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                1 + (state % 20) as u32 // 0.1 .. 2 ms
            };
            for (label, other) in [
                ("1.5 ms", run_cut(p, &pieces, &mut |_| 15)),
                ("0.4 ms", run_cut(p, &pieces, &mut |_| 4)),
                ("a random mix", run_cut(p, &pieces, &mut random)),
            ] {
                let d = max_diff(&base, &other);
                println!("{name} {case}: 1 ms vs {label}: {d:.2e} m");
                assert!(d <= CUT_BOUND, "{name} {case}: 1 ms vs {label} differ by {d:e} m");
                worst = worst.max(d);
            }
        }
    }
    println!("worst difference between cuts: {worst:.2e} m (bound {CUT_BOUND:e} m)");
}

/// For one step size, t = n h, t accumulated by adding h and a nanosecond grid give the
/// same trajectory bit for bit (both integrators).
#[test]
fn the_trajectory_is_bit_identical_whatever_the_float_time() {
    let (u, _) = closed_loop(4, 0.03);
    for integrator in [Integrator::Dopri5, Integrator::Rk4] {
        for h_ns in [1_000_000_u64, 500_000] {
            let h = h_ns as f64 * 1e-9;
            let per_sample = (1_000_000 / h_ns) as usize;
            let mut runs = Vec::new();
            for clock in 0..3 {
                let mut v = plant_vars(PlantParams { integrator, ..params(0.03) });
                let mut m = PlantModel::initialize(&mut v, 0.0, &mut Vec::new()).unwrap();
                let mut acc = 0.0;
                let mut bits = Vec::new();
                for n in 0..u.len() * per_sample {
                    let t = match clock {
                        0 => n as f64 * h,
                        1 => acc,
                        _ => (n as u64 * h_ns) as f64 / 1e9,
                    };
                    v.current = u[n / per_sample];
                    m.do_step(&mut v, t, h).unwrap();
                    acc += h;
                    bits.push([v.position.to_bits(), v.velocity.to_bits(), v.position_measured.to_bits()]);
                }
                runs.push(bits);
            }
            assert!(runs[0] == runs[1], "{integrator:?}, h = {h}: t = n h vs accumulated");
            assert!(runs[0] == runs[2], "{integrator:?}, h = {h}: t = n h vs nanosecond grid");
        }
    }
}
