//! The native master with the controller driven by its clock (`master/clocked.rs`):
//!
//! * `cs`, `cs-events` and `se` give the same trace bit for bit for every algorithm at
//!   h = T (library and `wafer-fmu simulate`, whose CSVs are byte-identical);
//! * at h = T/2 the clocked loops equal the loop without clocks at h = T/2, and at h = 2T
//!   they sample at every tick: the h = T loop recorded at every other point, bit for bit,
//!   where the loop without clocks (two samples inside each step, inputs held) differs;
//! * with a Model Exchange plant the ticks are events of the integration: at h = 2T the
//!   clocked loop is the h = T Model Exchange loop recorded at every other point;
//! * an FMI 2.0 controller and a bad interface name are refused before anything runs.

mod common;

use common::export;
use std::path::Path;
use std::process::Command;
use wafer_fmu::description::{FmiVersion, Start};
use wafer_fmu_tools::import::description::Interface;
use wafer_fmu_tools::master::{
    simulate, ControllerInterface, LoopFmus, LoopSetup, PlantMap, PlantOptions, Trace,
};

const REPO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
const T: f64 = 1e-3;

fn setup(algorithm: i32, stop: f64, step: f64, interface: ControllerInterface) -> LoopSetup {
    let mut s = LoopSetup { stop: Some(stop), step, controller_interface: interface, ..LoopSetup::default() };
    s.controller.insert("algorithm".into(), Start::Integer(algorithm));
    s.plant.insert("noise_seed".into(), Start::Integer(4));
    s.plant.insert("disturbance_amplitude".into(), Start::Real(0.03));
    s
}

/// Every column of `b` equals `a`'s at every `every`-th point, bit for bit.
fn assert_subsampled(a: &Trace, b: &Trace, every: usize, what: &str) {
    for (name, x, y) in [
        ("time", &a.time, &b.time),
        ("reference", &a.reference, &b.reference),
        ("measured", &a.measured, &b.measured),
        ("position", &a.position, &b.position),
        ("error", &a.error, &b.error),
        ("true_error", &a.true_error, &b.true_error),
        ("current", &a.current, &b.current),
    ] {
        assert_eq!((x.len() - 1) / every + 1, y.len(), "{what}: {name} lengths");
        if let Some(k) = (0..y.len()).find(|&k| x[k * every].to_bits() != y[k].to_bits()) {
            panic!("{what}: {name}[{k}] = {:e}, expected {:e}", y[k], x[k * every]);
        }
    }
}

const CLOCKED: [ControllerInterface; 2] =
    [ControllerInterface::CoSimulationEvents, ControllerInterface::ScheduledExecution];

#[test]
fn the_three_controller_interfaces_give_the_same_loop_bit_for_bit_for_every_algorithm() {
    let dir = export(FmiVersion::V3);
    let fmus = LoopFmus::open(dir.path()).unwrap();
    for algorithm in 1..=4 {
        let cs = simulate(&fmus, &setup(algorithm, 1.0, T, ControllerInterface::CoSimulation)).unwrap();
        assert_eq!(cs.time.len(), 1001);
        for interface in CLOCKED {
            let t = simulate(&fmus, &setup(algorithm, 1.0, T, interface)).unwrap();
            assert_subsampled(&cs, &t, 1, &format!("algorithm {algorithm}, {}", interface.name()));
        }
    }
}

#[test]
fn a_clocked_controller_samples_at_every_tick_whatever_the_masters_step() {
    let dir = export(FmiVersion::V3);
    let fmus = LoopFmus::open(dir.path()).unwrap();
    let algorithm = 4;
    let cs = |step| simulate(&fmus, &setup(algorithm, 1.0, step, ControllerInterface::CoSimulation)).unwrap();
    let (cs_t, cs_half, cs_double) = (cs(T), cs(T / 2.0), cs(2.0 * T));
    for interface in CLOCKED {
        let run = |step| simulate(&fmus, &setup(algorithm, 1.0, step, interface)).unwrap();
        // h = T/2: a tick at every other point, as the samples inside the steps.
        assert_subsampled(&cs_half, &run(T / 2.0), 1, &format!("{} at T/2", interface.name()));
        // h = 2T: the ticks between the points are events of the loop.
        let double = run(2.0 * T);
        assert_subsampled(&cs_t, &double, 2, &format!("{} at 2T", interface.name()));
        // Without clocks the controller samples twice per step with the inputs held.
        let differs = (0..double.current.len()).any(|k| double.current[k] != cs_double.current[k]);
        assert!(differs, "{}: at 2T the clock must make a difference", interface.name());
    }
}

#[test]
fn with_a_model_exchange_plant_the_ticks_are_events_of_the_integration() {
    let dir = export(FmiVersion::V3);
    let plant = dir.path().join("WaferStagePlant.fmu");
    let options = PlantOptions { interface: Some(Interface::ModelExchange), ..Default::default() };
    let fmus = LoopFmus::with_plant_options(dir.path(), &plant, PlantMap::ours(), options).unwrap();
    let me_t = simulate(&fmus, &setup(1, 0.5, T, ControllerInterface::CoSimulation)).unwrap();
    for interface in CLOCKED {
        let at_t = simulate(&fmus, &setup(1, 0.5, T, interface)).unwrap();
        assert_subsampled(&me_t, &at_t, 1, &format!("Model Exchange, {} at T", interface.name()));
        let at_2t = simulate(&fmus, &setup(1, 0.5, 2.0 * T, interface)).unwrap();
        assert_subsampled(&me_t, &at_2t, 2, &format!("Model Exchange, {} at 2T", interface.name()));
    }
}

fn wafer(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_wafer-fmu")).current_dir(REPO).args(args).output().unwrap()
}

fn text(o: &std::process::Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

#[test]
fn the_simulate_command_runs_each_interface_and_refuses_what_cannot_be_clocked() {
    let d3 = export(FmiVersion::V3);
    let d2 = export(FmiVersion::V2);
    let out = tempfile::tempdir().unwrap();
    let csv = |name: &str| out.path().join(format!("{name}.csv"));
    let fmus = d3.path().to_str().unwrap();
    let mut lines = vec![];
    for (_, name) in ControllerInterface::ALL {
        let c = csv(name);
        let o = wafer(&[
            "simulate",
            "--fmus",
            fmus,
            "--stop",
            "0.5",
            "--controller-interface",
            name,
            "--csv",
            c.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{name}: {}", text(&o));
        lines.push(String::from_utf8_lossy(&o.stdout).into_owned());
    }
    assert!(lines.iter().all(|l| *l == lines[0]), "{lines:?}");
    let read = |name: &str| std::fs::read(csv(name)).unwrap();
    assert_eq!(read("cs"), read("cs-events"));
    assert_eq!(read("cs"), read("se"));
    // An FMI 2.0 controller has no clock; nothing is written.
    let c = out.path().join("never.csv");
    let o = wafer(&[
        "simulate",
        "--fmus",
        d2.path().to_str().unwrap(),
        "--controller-interface",
        "se",
        "--csv",
        c.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(text(&o).contains("is an FMI 2.0 FMU, which has no clocks"), "{}", text(&o));
    assert!(!Path::new(&c).exists());
    let o = wafer(&[
        "simulate",
        "--fmus",
        fmus,
        "--controller-interface",
        "events",
        "--csv",
        c.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("--controller-interface events: expected cs (Co-Simulation), cs-events"),
        "{}",
        text(&o)
    );
    assert!(!Path::new(&c).exists());
}
