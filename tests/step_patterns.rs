//! The controller's outputs at any communication step, against an oracle.
//!
//! With constant inputs the command of sample k is the same whatever the master's steps
//! are, so one run with h = T gives the exact sequence c_0, c_1, ... The rule (see the
//! module doc of `src/models/controller.rs`): at every communication point t the outputs
//! are those of the latest sample k whose command is due, (k + 1) T <= t, and the start
//! values before the first one is due. This checks the rule at every point of six step
//! patterns (1.5 T, 0.4 T straddling the sample instants, 10 T, a start off the grid, a
//! seeded random mix of 0.05 T to 3.5 T, and a rollback with fmi2SetFMUstate followed by
//! another pattern), for all four algorithms, through the archive's C API.

use wafer_fmu::description::Start;
use wafer_fmu_tools::export::config::Config;
use wafer_fmu_tools::import::host::{Fmu, Slave};

const T: f64 = 1e-3;
const SAMPLES: usize = 60;
const OUTPUTS: [&str; 7] =
    ["current", "tracking_error", "sliding_variable", "u_eq", "u_st", "u_nn", "nn_estimate"];
/// Constant inputs: a 2 um error with the reference moving at constant velocity.
const INPUTS: [(&str, f64); 4] = [
    ("position_measured", 2e-6),
    ("reference_position", 0.0),
    ("reference_velocity", 0.01),
    ("reference_acceleration", 0.0),
];

fn controller_fmu() -> (tempfile::TempDir, Fmu) {
    let dir = tempfile::tempdir().unwrap();
    let lib = wafer_fmu_tools::export::find_library().unwrap();
    wafer_fmu_tools::export::export(&Config::default(), &lib, dir.path()).unwrap();
    let fmu = Fmu::open(&dir.path().join("WaferStageController.fmu")).unwrap();
    (dir, fmu)
}

fn start<'a>(fmu: &'a Fmu, algorithm: i32) -> Slave<'a> {
    let mut s = fmu.instantiate("controller", false).unwrap();
    s.set_by_name("algorithm", Start::Integer(algorithm)).unwrap();
    s.setup_experiment(0.0, None).unwrap();
    s.enter_initialization_mode().unwrap();
    s.exit_initialization_mode().unwrap();
    let vrs: Vec<u32> = INPUTS.iter().map(|(n, _)| fmu.real(n).unwrap()).collect();
    let values: Vec<f64> = INPUTS.iter().map(|(_, v)| *v).collect();
    s.set_real(&vrs, &values).unwrap();
    s
}

fn outputs(fmu: &Fmu, s: &mut Slave) -> Vec<u64> {
    let vrs: Vec<u32> = OUTPUTS.iter().map(|n| fmu.real(n).unwrap()).collect();
    let mut v = vec![0.0; vrs.len()];
    s.get_real(&vrs, &mut v).unwrap();
    v.into_iter().map(f64::to_bits).collect()
}

/// The aligned run: `seq[k]` is what the outputs are from (k + 1) T on; `seq` has the
/// start values as its first entry, so the output at t is `seq[floor(t / T)]`.
fn oracle(fmu: &Fmu, algorithm: i32) -> Vec<Vec<u64>> {
    let mut s = start(fmu, algorithm);
    let mut seq = vec![outputs(fmu, &mut s)];
    for k in 0..SAMPLES {
        s.do_step(k as f64 * T, T).unwrap();
        seq.push(outputs(fmu, &mut s));
    }
    // Constant inputs must still give a sequence that moves, or the test proves little: PID,
    // FOSTA and ANN-FSA integrate, so every sample's command differs; SMC is static, so its
    // commands differ from the start values only (the check then pins the first due instant).
    let distinct = seq.iter().collect::<std::collections::BTreeSet<_>>().len();
    let want = if algorithm == 2 { 2 } else { SAMPLES };
    assert!(distinct >= want, "algorithm {algorithm}: {distinct} distinct outputs in {} points", seq.len());
    seq
}

/// Index into the oracle at communication point `t` (points within 1e-9 s of an
/// instant are that instant).
fn due(t: f64) -> usize {
    ((t / T) + 1e-6).floor() as usize
}

/// Steps of the pattern from 0, as (t, h) with t = the sum of the earlier steps.
fn steps(sizes: &[f64]) -> Vec<(f64, f64)> {
    let mut t = 0.0;
    let mut out = Vec::new();
    for &h in sizes {
        if t + h > (SAMPLES as f64 - 0.5) * T {
            break;
        }
        out.push((t, h));
        t += h;
    }
    out
}

fn repeat(h: f64) -> Vec<f64> {
    vec![h; (SAMPLES as f64 * T / h) as usize + 1]
}

/// A seeded random mix of steps between 0.05 T and 3.5 T (a linear congruential generator:
/// the pattern must not depend on a crate's version).
fn random_mix(seed: u64) -> Vec<f64> {
    let mut x = seed;
    (0..400)
        .map(|_| {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let u = (x >> 11) as f64 / (1u64 << 53) as f64;
            (0.05 + 3.45 * u) * T
        })
        .collect()
}

fn check_pattern(fmu: &Fmu, algorithm: i32, seq: &[Vec<u64>], name: &str, sizes: &[f64]) -> usize {
    let mut s = start(fmu, algorithm);
    assert_eq!(outputs(fmu, &mut s), seq[0], "algorithm {algorithm}, {name}: at t = 0");
    let mut points = 0;
    for (t, h) in steps(sizes) {
        s.do_step(t, h).unwrap();
        let at = t + h;
        assert_eq!(
            outputs(fmu, &mut s),
            seq[due(at)],
            "algorithm {algorithm}, {name}: outputs at t = {at} must be those of sample {} (due at {} s)",
            due(at) as i64 - 1,
            due(at) as f64 * T
        );
        points += 1;
    }
    points
}

#[test]
fn outputs_at_every_point_of_every_step_pattern_follow_the_rule() {
    let (_dir, fmu) = controller_fmu();
    let mut off_grid_start = vec![0.3 * T];
    off_grid_start.extend(repeat(T));
    let patterns: Vec<(&str, Vec<f64>)> = vec![
        ("h = 1.5 T", repeat(1.5 * T)),
        ("h = 0.4 T", repeat(0.4 * T)),
        ("h = 10 T", repeat(10.0 * T)),
        ("0.3 T, then h = T", off_grid_start),
        ("random mix 1", random_mix(1)),
        ("random mix 2", random_mix(2)),
    ];
    for algorithm in 1..=4 {
        let seq = oracle(&fmu, algorithm);
        for (name, sizes) in &patterns {
            let points = check_pattern(&fmu, algorithm, &seq, name, sizes);
            assert!(points >= 5, "{name}: only {points} points");
        }
    }
}

#[test]
fn the_rule_holds_after_a_rollback() {
    let (_dir, fmu) = controller_fmu();
    for algorithm in 1..=4 {
        let seq = oracle(&fmu, algorithm);
        let mut s = start(&fmu, algorithm);
        // To 2.5 T in two steps of 1.25 T, save, try a long step, roll back.
        s.do_step(0.0, 1.25 * T).unwrap();
        s.do_step(1.25 * T, 1.25 * T).unwrap();
        let saved = s.get_state().unwrap();
        s.do_step(2.5 * T, 7.3 * T).unwrap();
        assert_eq!(outputs(&fmu, &mut s), seq[due(9.8 * T)], "algorithm {algorithm}: after the long step");
        s.set_state(&saved).unwrap();
        assert_eq!(outputs(&fmu, &mut s), seq[2], "algorithm {algorithm}: after the rollback to 2.5 T");
        // Continue from 2.5 T with a random mix.
        let mut t = 2.5 * T;
        for h in random_mix(7) {
            if t + h > (SAMPLES as f64 - 0.5) * T {
                break;
            }
            s.do_step(t, h).unwrap();
            t += h;
            assert_eq!(
                outputs(&fmu, &mut s),
                seq[due(t)],
                "algorithm {algorithm}: at t = {t} after the rollback"
            );
        }
        s.free_state(saved).unwrap();
    }
}

#[test]
fn masters_that_round_time_differently_get_the_same_outputs() {
    // t accumulated by adding h, t = n h, and a nanosecond grid: all within the tolerance
    // of the sample instants, so every output is bit for bit the same.
    let (_dir, fmu) = controller_fmu();
    for algorithm in 1..=4 {
        let seq = oracle(&fmu, algorithm);
        let h = 0.1 * T;
        let mut s = start(&fmu, algorithm);
        let mut t = 0.0;
        for n in 0..(SAMPLES * 10 - 5) {
            s.do_step(t, h).unwrap();
            t += h;
            assert_eq!(
                outputs(&fmu, &mut s),
                seq[(n + 1) / 10],
                "algorithm {algorithm}: accumulated t = {t}"
            );
        }
        let mut s = start(&fmu, algorithm);
        for n in 0..(SAMPLES * 10 - 5) as u64 {
            let (t0, t1) = ((n * 100_000) as f64 * 1e-9, ((n + 1) * 100_000) as f64 * 1e-9);
            s.do_step(t0, t1 - t0).unwrap();
            assert_eq!(outputs(&fmu, &mut s), seq[(n as usize + 1) / 10], "algorithm {algorithm}: ns grid");
        }
    }
}
