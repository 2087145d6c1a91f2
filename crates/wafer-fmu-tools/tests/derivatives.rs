//! The plant's directional and adjoint derivatives through the exported archives' C API
//! (the tools' FMI 2.0 and 3.0 hosts), and `master::linearize` on them:
//!
//! * at random states and inputs (positions over several magnet pitches, velocities inside
//!   the Coulomb smoothing and beyond it, currents on both sides of zero below the limit,
//!   with the disturbance on) the Jacobian from unit seeds equals the central differences
//!   of the FMU's own derivatives and outputs (fmi2GetDerivatives / fmi2GetReal after
//!   fmi2SetContinuousStates / fmi2SetReal), FMI 2.0 and 3.0 Model Exchange, and of the
//!   Co-Simulation outputs with respect to the inputs. The steps (1e-6 of each variable's
//!   scale) leave a truncation error `F''' h^2 / 6` and a rounding error `1e-16 |F| / h`,
//!   both below 1e-7 of the row's largest entry; the tolerance is 1e-6 of it;
//! * the adjoint derivative is the transpose;
//! * the nominal model (friction, ripple, cogging, cable and disturbance off) gives the
//!   closed form `A = [[0, 1], [0, -Kv/M]]`, `B = [[0, 0], [Ke/M, 1/M]]` at every state,
//!   and `linearize()` gives it with C and D to 1e-12 relative;
//! * bad value references, variables that are neither unknowns nor knowns and calls in the
//!   wrong state are refused with a message naming them, and the instance goes on.

mod common;

use common::export;
use std::collections::BTreeMap;
use std::path::Path;
use wafer_fmu::description::{FmiVersion, Start};
use wafer_fmu_tools::import::any::{AnyFmu, AnySlave};
use wafer_fmu_tools::import::description::Interface;
use wafer_fmu_tools::master::linearize::{linearize, Method, OperatingPoint};
use wafer_fmu_tools::master::PlantMap;

const PLANT: &str = "WaferStagePlant.fmu";
const TIME: u32 = 0;

/// A small deterministic generator of uniform numbers in [-0.5, 0.5).
struct Uniform(u64);

impl Uniform {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}

/// The names of the unknowns and knowns of Model Exchange.
const UNKNOWNS: [&str; 6] =
    ["velocity", "acceleration", "position_measured", "position", "velocity", "applied_current"];
const STATES: [&str; 2] = ["position", "velocity"];
const INPUTS: [&str; 2] = ["current", "external_force"];

fn vrs(fmu: &AnyFmu, names: &[&str]) -> Vec<u32> {
    names.iter().map(|n| fmu.real(n).unwrap()).collect()
}

/// An instance with `params` set, initialized, in Continuous-Time Mode (Model Exchange)
/// or Step Mode (Co-Simulation).
fn running<'a>(fmu: &'a AnyFmu, params: &BTreeMap<&str, f64>) -> AnySlave<'a> {
    let mut s = fmu.instantiate("plant", false).unwrap();
    for (k, v) in params {
        s.set_by_name(k, Start::Real(*v)).unwrap();
    }
    s.enter_initialization_mode(0.0, None).unwrap();
    s.exit_initialization_mode().unwrap();
    if fmu.interface() == Interface::ModelExchange {
        s.update_discrete_states().unwrap();
        s.enter_continuous_time_mode().unwrap();
    }
    s
}

/// Column j of the Jacobian: the directional derivative with the seed e_j.
fn jacobian(s: &mut AnySlave<'_>, unknowns: &[u32], knowns: &[u32]) -> Vec<Vec<f64>> {
    let mut columns = Vec::new();
    for j in 0..knowns.len() {
        let mut seed = vec![0.0; knowns.len()];
        seed[j] = 1.0;
        let mut col = vec![f64::NAN; unknowns.len()];
        s.get_directional_derivative(unknowns, knowns, &seed, &mut col).unwrap();
        columns.push(col);
    }
    columns
}

/// The FMU's derivatives and the outputs (UNKNOWNS[2..]) at (t, x, u).
fn evaluate(s: &mut AnySlave<'_>, fmu: &AnyFmu, t: f64, x: [f64; 2], u: [f64; 2]) -> Vec<f64> {
    s.set_time(t).unwrap();
    s.set_real(&vrs(fmu, &INPUTS), &u).unwrap();
    s.set_continuous_states(&x).unwrap();
    let mut dx = [0.0; 2];
    s.get_derivatives(&mut dx).unwrap();
    let mut y = vec![0.0; 4];
    s.get_real(&vrs(fmu, &UNKNOWNS[2..]), &mut y).unwrap();
    let mut out = dx.to_vec();
    out.extend(y);
    out
}

fn assert_columns_match(exact: &[Vec<f64>], fd: &[Vec<f64>], what: &str) {
    let rows = exact[0].len();
    for i in 0..rows {
        let scale = exact.iter().chain(fd).fold(0.0f64, |m, c| m.max(c[i].abs()));
        for (j, (e, f)) in exact.iter().zip(fd).enumerate() {
            assert!(
                (e[i] - f[i]).abs() <= 1e-6 * scale,
                "{what}: d unknown {i} / d known {j}: {} vs central difference {}",
                e[i],
                f[i]
            );
        }
    }
}

fn disturbed() -> BTreeMap<&'static str, f64> {
    BTreeMap::from([("disturbance_amplitude", 0.03), ("disturbance_frequency", 1.3)])
}

fn model_exchange_matches_central_differences(version: FmiVersion) {
    let dir = export(version);
    let fmu = AnyFmu::open_as(&dir.path().join(PLANT), Interface::ModelExchange).unwrap();
    let mut s = running(&fmu, &disturbed());
    let unknowns = vrs(&fmu, &UNKNOWNS);
    let mut knowns = vrs(&fmu, &STATES);
    knowns.extend(vrs(&fmu, &INPUTS));
    if version == FmiVersion::V3 {
        knowns.push(TIME);
    }
    let mut rng = Uniform(42);
    for n in 0..300 {
        let x = [0.12 * rng.next(), [1e-4, 1e-3, 0.1][n % 3] * 2.0 * rng.next()];
        let u = [5.9 * rng.next(), 2.0 * rng.next()];
        let t = 1.0 + rng.next();
        if (u[0].abs() - 3.0).abs() < 1e-3 {
            continue;
        }
        evaluate(&mut s, &fmu, t, x, u);
        let exact = jacobian(&mut s, &unknowns, &knowns);
        let steps = [1e-6 * 0.024, 1e-6 * x[1].abs().max(1e-4), 1e-6, 1e-6, 1e-6];
        let mut fd = Vec::new();
        for (j, h) in steps.iter().enumerate().take(knowns.len()) {
            let shifted = |sign: f64| {
                let (mut t, mut x, mut u) = (t, x, u);
                match j {
                    0 | 1 => x[j] += sign * h,
                    2 | 3 => u[j - 2] += sign * h,
                    _ => t += sign * h,
                }
                (t, x, u)
            };
            let (tp, xp, up) = shifted(1.0);
            let plus = evaluate(&mut s, &fmu, tp, xp, up);
            let (tm, xm, um) = shifted(-1.0);
            let minus = evaluate(&mut s, &fmu, tm, xm, um);
            fd.push(plus.iter().zip(&minus).map(|(p, m)| (p - m) / (2.0 * h)).collect::<Vec<_>>());
        }
        // The FMU's own velocity output and der(position) are the same variable: FD gives
        // both rows from the state derivative and the output read.
        assert_columns_match(&exact, &fd, &format!("FMI {version:?} at x = {x:?}, u = {u:?}, t = {t}"));
        // The reading is held between samples: its row is zero.
        assert!(exact.iter().all(|c| c[2] == 0.0));
        if version == FmiVersion::V3 {
            // The adjoint is the transpose: seed e_i over the unknowns gives row i.
            evaluate(&mut s, &fmu, t, x, u);
            for i in 0..unknowns.len() {
                let mut seed = vec![0.0; unknowns.len()];
                seed[i] = 1.0;
                let mut row = vec![f64::NAN; knowns.len()];
                s.get_adjoint_derivative(&unknowns, &knowns, &seed, &mut row).unwrap();
                for (j, r) in row.iter().enumerate() {
                    assert_eq!(*r, exact[j][i], "adjoint row {i}, column {j}");
                }
            }
        }
    }
}

#[test]
fn fmi2_model_exchange_matches_central_differences() {
    model_exchange_matches_central_differences(FmiVersion::V2);
}

#[test]
fn fmi3_model_exchange_matches_central_differences_and_the_adjoint_is_its_transpose() {
    model_exchange_matches_central_differences(FmiVersion::V3);
}

/// Co-Simulation: the outputs with respect to the inputs at a communication point, against
/// central differences of fmi2GetReal after fmi2SetReal (only `applied_current` has direct
/// feedthrough).
#[test]
fn co_simulation_outputs_match_central_differences_with_respect_to_the_inputs() {
    for version in [FmiVersion::V2, FmiVersion::V3] {
        let dir = export(version);
        let fmu = AnyFmu::open_as(&dir.path().join(PLANT), Interface::CoSimulation).unwrap();
        let mut s = running(&fmu, &disturbed());
        let outputs = vrs(&fmu, &UNKNOWNS[2..]);
        let inputs = vrs(&fmu, &INPUTS);
        let mut rng = Uniform(7);
        let mut t = 0.0;
        for _ in 0..50 {
            let u = [5.9 * rng.next(), 2.0 * rng.next()];
            s.set_real(&inputs, &u).unwrap();
            s.do_step(t, 1e-3).unwrap();
            t += 1e-3;
            if (u[0].abs() - 3.0).abs() < 1e-3 {
                continue;
            }
            let exact = jacobian(&mut s, &outputs, &inputs);
            let mut fd = Vec::new();
            for j in 0..2 {
                let mut read = |sign: f64| {
                    let mut v = u;
                    v[j] += sign * 1e-6;
                    s.set_real(&inputs, &v).unwrap();
                    let mut y = vec![0.0; outputs.len()];
                    s.get_real(&outputs, &mut y).unwrap();
                    y
                };
                let (p, m) = (read(1.0), read(-1.0));
                fd.push(p.iter().zip(&m).map(|(p, m)| (p - m) / 2e-6).collect::<Vec<_>>());
            }
            s.set_real(&inputs, &u).unwrap();
            assert_columns_match(&exact, &fd, &format!("FMI {version:?} CS at u = {u:?}"));
            let slope = if u[0].abs() < 3.0 { 1.0 } else { 0.0 };
            assert_eq!(exact[0][3], slope);
        }
    }
}

fn nominal() -> BTreeMap<&'static str, f64> {
    BTreeMap::from([
        ("coulomb_friction", 0.0),
        ("cogging_force", 0.0),
        ("ripple_factor", 0.0),
        ("cable_force", 0.0),
        ("cable_stiffness", 0.0),
    ])
}

/// The nominal model's closed form (docs/model.md §2 defaults).
const M: f64 = 10.0;
const KE: f64 = 33.2554;
const KV: f64 = 14.196;

fn close(got: f64, want: f64) -> bool {
    (got - want).abs() <= 1e-12 * want.abs().max(1e-300) || got == want
}

#[test]
fn the_nominal_model_has_the_closed_form_jacobian_at_every_state() {
    for version in [FmiVersion::V2, FmiVersion::V3] {
        let dir = export(version);
        let fmu = AnyFmu::open_as(&dir.path().join(PLANT), Interface::ModelExchange).unwrap();
        let mut s = running(&fmu, &nominal());
        let unknowns = vrs(&fmu, &UNKNOWNS[..2]);
        let mut knowns = vrs(&fmu, &STATES);
        knowns.extend(vrs(&fmu, &INPUTS));
        let want = [[0.0, 0.0], [1.0, -KV / M], [0.0, KE / M], [0.0, 1.0 / M]];
        let mut rng = Uniform(3);
        for _ in 0..50 {
            evaluate(&mut s, &fmu, 0.5, [0.1 * rng.next(), 0.1 * rng.next()], [5.0 * rng.next(), rng.next()]);
            let j = jacobian(&mut s, &unknowns, &knowns);
            for (c, w) in j.iter().zip(&want) {
                assert!(close(c[0], w[0]) && close(c[1], w[1]), "FMI {version:?}: {j:?} vs {want:?}");
            }
        }
    }
}

#[test]
fn linearize_gives_the_closed_form_of_the_nominal_model() {
    for version in [FmiVersion::V2, FmiVersion::V3] {
        let dir = export(version);
        let params = nominal().into_iter().map(|(k, v)| (k.to_string(), Start::Real(v))).collect();
        let point = OperatingPoint { position: 0.013, velocity: -0.02, current: 0.7 };
        let l = linearize(&dir.path().join(PLANT), &PlantMap::ours(), &params, &point).unwrap();
        assert_eq!(l.method, Method::DirectionalDerivatives);
        assert_eq!(l.states, ["position", "velocity"]);
        assert_eq!(l.inputs, ["current", "external_force"]);
        assert_eq!(l.outputs, ["position_measured", "position", "velocity", "applied_current"]);
        let want_a = [[0.0, 1.0], [0.0, -KV / M]];
        let want_b = [[0.0, 0.0], [KE / M, 1.0 / M]];
        let want_c = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 0.0]];
        let want_d = [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [1.0, 0.0]];
        let check = |got: &Vec<Vec<f64>>, want: &[[f64; 2]], name: &str| {
            assert_eq!(got.len(), want.len(), "{name}");
            for (g, w) in got.iter().zip(want) {
                assert!(
                    close(g[0], w[0]) && close(g[1], w[1]),
                    "FMI {version:?} {name}: {got:?} vs {want:?}"
                );
            }
        };
        check(&l.a, &want_a, "A");
        check(&l.b, &want_b, "B");
        check(&l.c, &want_c, "C");
        check(&l.d, &want_d, "D");
        // Saturated: the current's column is zero.
        let point = OperatingPoint { current: 4.0, ..point };
        let l = linearize(&dir.path().join(PLANT), &PlantMap::ours(), &params, &point).unwrap();
        assert_eq!((l.b[1][0], l.d[3][0]), (0.0, 0.0));
    }
}

/// The error of a refused call, with what the FMU logged.
fn refused(r: Result<(), wafer_fmu_tools::import::host::HostError>, needle: &str) {
    let e = r.expect_err(needle).0;
    assert!(e.contains(needle), "expected {needle:?} in: {e}");
}

#[test]
fn misuse_is_refused_with_a_message_and_the_instance_goes_on() {
    for version in [FmiVersion::V2, FmiVersion::V3] {
        let dir = export(version);
        let path = dir.path().join(PLANT);
        let fmu = AnyFmu::open_as(&path, Interface::ModelExchange).unwrap();
        let [position, velocity, current, mass, acceleration] =
            ["position", "velocity", "current", "mass", "acceleration"].map(|n| fmu.real(n).unwrap());
        let mut out = [0.0];
        // Before initialization.
        let mut s = fmu.instantiate("plant", false).unwrap();
        refused(
            s.get_directional_derivative(&[acceleration], &[position], &[1.0], &mut out),
            "must not be called in state Instantiated",
        );
        // An FMI 3.0 instance is in Terminated after a refused call (FMI 3.0, 2.3.1).
        s.reset().unwrap();
        // Initialization Mode: the inputs are knowns, the parameters are not provided.
        s.enter_initialization_mode(0.0, None).unwrap();
        s.get_directional_derivative(&[acceleration], &[current], &[1.0], &mut out).unwrap();
        assert!(close(out[0], 33.2554 * (1.0 - 0.02 * 0.7f64.sin()) / 10.0), "{out:?}");
        refused(
            s.get_directional_derivative(&[acceleration], &[mass], &[1.0], &mut out),
            "parameters are not provided",
        );
        drop(s);
        let mut s = running(&fmu, &BTreeMap::new());
        let bad = 999_999;
        refused(
            s.get_directional_derivative(&[bad], &[position], &[1.0], &mut out),
            "unknown value reference",
        );
        refused(
            s.get_directional_derivative(&[acceleration], &[bad], &[1.0], &mut out),
            "unknown value reference",
        );
        refused(
            s.get_directional_derivative(&[current], &[position], &[1.0], &mut out),
            "current, an input variable, not an unknown",
        );
        refused(
            s.get_directional_derivative(&[acceleration], &[mass], &[1.0], &mut out),
            "mass, a parameter variable, not a known",
        );
        if version == FmiVersion::V3 {
            refused(
                s.get_directional_derivative(&[TIME], &[position], &[1.0], &mut out),
                "is time, the independent variable, a known",
            );
            let seed = fmu.real("noise_seed").err();
            assert!(seed.is_some(), "noise_seed is an Int32");
            // Model Exchange refused calls leave an FMI 3.0 instance in Terminated; the
            // derivatives still answer there, and a reset brings it back.
            s.get_directional_derivative(&[acceleration], &[velocity], &[1.0], &mut out).unwrap();
            s.reset().unwrap();
            drop(s);
            s = running(&fmu, &BTreeMap::new());
        }
        // The instance goes on.
        let mut dx = [0.0; 2];
        s.get_derivatives(&mut dx).unwrap();
        s.get_directional_derivative(&[acceleration, velocity], &[velocity], &[1.0], &mut [0.0; 2]).unwrap();
        drop(s);
        // Co-Simulation: the states are no knowns.
        let cs = AnyFmu::open_as(&path, Interface::CoSimulation).unwrap();
        let mut s = running(&cs, &BTreeMap::new());
        refused(
            s.get_directional_derivative(&[acceleration], &[position], &[1.0], &mut out),
            "a known in Model Exchange only",
        );
        s.get_directional_derivative(&[acceleration], &[current], &[1.0], &mut out).unwrap();
        assert!(out[0] > 3.0, "{out:?}");
    }
}

/// The other models keep refusing.
#[test]
fn the_other_models_provide_no_directional_derivatives() {
    let dir = export(FmiVersion::V2);
    let fmu = AnyFmu::open(&dir.path().join("ScanTrajectory.fmu")).unwrap();
    assert!(!fmu.description().provides_directional_derivatives(Interface::CoSimulation));
    let mut s = running(&fmu, &BTreeMap::new());
    refused(s.get_directional_derivative(&[], &[], &[], &mut []), "providesDirectionalDerivative=\"false\"");
    let plant = AnyFmu::open_as(&dir.path().join(PLANT), Interface::ModelExchange).unwrap();
    let d = plant.description();
    assert!(d.provides_directional_derivatives(Interface::ModelExchange));
    assert!(d.provides_directional_derivatives(Interface::CoSimulation));
    let _ = Path::new(PLANT);
}
