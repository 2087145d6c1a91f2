//! Per-sample cost of the controllers, in pure Rust and through the FMI 2.0 C API; plant
//! and trajectory doStep; the native closed loop of the full scan.
//!
//! * `controller_rust/<ALG>`: `Controller::step` on the sample stream below.
//! * `controller_capi/<ALG>`: the controller FMU (the exported archive, dlopened by
//!   [`wafer_fmu_tools::import::host::Fmu`]): one fmi2SetReal of the 4 inputs, one fmi2DoStep of one
//!   sample period (1 ms), one fmi2GetReal of `current`. `algorithm` is set with
//!   fmi2SetInteger before initialization (PID = 1, SMC = 2, FOSTA = 3, ANN_FSA = 4).
//! * `model_capi/plant_doStep`: WaferStagePlant fmi2DoStep of 1 ms (the default DOPRI5
//!   integrator), the current changed (fmi2SetReal) every 16th step.
//! * `model_capi/trajectory_doStep`: ScanTrajectory fmi2DoStep of 1 ms.
//! * `closed_loop/native_scan`: `wafer_fmu_tools::master::simulate` of the full scan (6.796 s at
//!   1 kHz, three FMUs, Jacobi), instantiation and termination included.
//! * `closed_loop_plant/model_exchange` and `closed_loop_plant/co_simulation`: the native
//!   loop of the full scan with WaferStagePlant.fmu given as `--plant`, run as Model
//!   Exchange (integrated by the master with DOPRI5 / DOP853 / Radau IIA) and as co-simulation.
//! * `closed_loop/testbed_scan`: the same loop inside WaferStageTestbed.fmu, one fmi2DoStep
//!   over the whole scan (when that archive is there).
//!
//! The sample stream is the scan reference (position, velocity, acceleration of the default
//! trajectory) with a measured position off by a few micrometres (two sinusoids): the
//! tracking error a controller sees in the loop. Every instance (Rust or FMU) runs one
//! scan (6796 samples) and is then reset and re-initialized outside the timed region, so
//! that the simulated time stays within the scan.
//!
//! Before timing, the pure-Rust controllers are checked to produce, bit for bit, the
//! currents of the FMU (same parameters: the FMU's start values).
//!
//! After criterion, `interleaved:` lines: each controller in pure Rust and through the C
//! API timed in alternating bursts of 1000 samples (2000 rounds, medians), and the full scan
//! with the project's plant as Model Exchange and as co-simulation, one scan of each per
//! round (61 rounds): the ratios that benches/run.sh checks, since other load on the
//! machine shifts both sides alike there, while criterion measures them seconds apart.
//! Written to `$WAFER_BENCH_OUT/paired_fmi.json`.
//!
//! Archives: `$WAFER_FMU_DIST` when it holds the three `.fmu` (benches/run.sh exports
//! them there, for the Python loop too), otherwise exported to a temporary folder with
//! `wafer_fmu_tools::export::export`.
//!
//! `cargo bench --bench fmi [-- FILTER]` (the filter `paired` runs only the interleaved
//! part). Under `cargo test` (no `--bench`) criterion runs each benchmark once and the
//! interleaved part makes 2 rounds of 10 samples.

mod common;

use common::paired;
use criterion::{BenchmarkId, Criterion};
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use wafer_fmu::control::ann_fsa::{AnnFsa, AnnFsaParams};
use wafer_fmu::control::fosta::{Fosta, FostaParams};
use wafer_fmu::control::pid::{Pid, PidParams};
use wafer_fmu::control::smc::{Smc, SmcParams};
use wafer_fmu::control::{CommonParams, Controller, Sample};
use wafer_fmu::models::wafer_stage_controller::Vars;
use wafer_fmu::trajectory::{Trajectory, TrajectoryParams};
use wafer_fmu_tools::export::config::Config;
use wafer_fmu_tools::import::description::Interface;
use wafer_fmu_tools::import::host::{Fmu, Slave};
use wafer_fmu_tools::master::{simulate, LoopFmus, LoopSetup, PlantMap, PlantOptions};

const T: f64 = 1e-3;
const ALGORITHMS: [(&str, i32); 4] = [("PID", 1), ("SMC", 2), ("FOSTA", 3), ("ANN_FSA", 4)];

// ------------------------------------------------------------------ archives

/// The folder with the three archives (and the temporary folder to keep alive).
fn archives() -> (PathBuf, Option<tempfile::TempDir>) {
    let names = ["ScanTrajectory.fmu", "WaferStageController.fmu", "WaferStagePlant.fmu"];
    if let Some(d) = std::env::var_os("WAFER_FMU_DIST").map(PathBuf::from) {
        if names.iter().all(|n| d.join(n).is_file()) {
            return (d, None);
        }
        eprintln!("WAFER_FMU_DIST={} lacks the archives: exporting to a temporary folder", d.display());
    }
    let tmp = tempfile::Builder::new().prefix("wafer-fmu-bench-").tempdir().unwrap();
    let lib = wafer_fmu_tools::export::find_library().unwrap();
    wafer_fmu_tools::export::export(&Config::default(), &lib, tmp.path()).unwrap();
    (tmp.path().to_path_buf(), Some(tmp))
}

// ------------------------------------------------------------------ the sample stream

/// One scan of samples: the reference and a measured position a few um off.
fn stream() -> Vec<Sample> {
    let traj = Trajectory::new(TrajectoryParams::default()).unwrap();
    let n = (traj.duration() / T).round() as usize;
    (0..n)
        .map(|k| {
            let t = k as f64 * T;
            let r = traj.eval(t);
            let e = 3e-6 * (2.0 * std::f64::consts::PI * 5.0 * t).sin()
                + 1e-6 * (2.0 * std::f64::consts::PI * 37.0 * t + 0.3).sin();
            Sample {
                position_measured: r.position + e,
                reference_position: r.position,
                reference_velocity: r.velocity,
                reference_acceleration: r.acceleration,
            }
        })
        .collect()
}

fn inputs(s: &Sample) -> [f64; 4] {
    [s.position_measured, s.reference_position, s.reference_velocity, s.reference_acceleration]
}

// ------------------------------------------------------------------ pure-Rust controllers

/// The four controllers, built with the FMU's start values (the mapping of
/// src/models/controller.rs), called through an enum as the FMU does (same boxing).
#[allow(clippy::large_enum_variant)]
enum AnyRust {
    Pid(Pid),
    Smc(Smc),
    Fosta(Fosta),
    AnnFsa(Box<AnnFsa>),
}

impl AnyRust {
    fn new(algorithm: i32) -> AnyRust {
        let v = Vars::default();
        let common = CommonParams {
            sample_period: v.sample_period,
            a_nominal: v.A_nominal,
            b_nominal: v.B_nominal,
            current_limit: v.current_limit,
        };
        let fosta = FostaParams {
            common,
            length_unit: v.length_unit,
            eta: v.eta,
            sig_exponent: v.sig_exponent,
            alpha1: v.alpha1,
            alpha2: v.alpha2,
            h1: v.h1,
            h2: v.h2,
            ..FostaParams::default()
        };
        match algorithm {
            1 => AnyRust::Pid(
                Pid::new(PidParams {
                    common,
                    crossover_frequency: v.pid_crossover_frequency,
                    feedforward: v.pid_feedforward,
                })
                .unwrap(),
            ),
            2 => AnyRust::Smc(
                Smc::new(SmcParams {
                    common,
                    lambda: v.smc_lambda,
                    gain: v.smc_gain,
                    boundary_layer: v.smc_boundary_layer,
                })
                .unwrap(),
            ),
            3 => AnyRust::Fosta(Fosta::new(fosta).unwrap()),
            _ => AnyRust::AnnFsa(Box::new(
                AnnFsa::new(AnnFsaParams {
                    rho: v.rho,
                    gamma: v.gamma,
                    nn_width: v.nn_width,
                    kappa: v.kappa,
                    nn_input_scale_z: v.nn_input_scale_z,
                    nn_input_scale_dz: v.nn_input_scale_dz,
                    dz_filter_cutoff: v.dz_filter_cutoff,
                    w_max: v.w_max,
                    leakage: v.leakage,
                    ..AnnFsaParams::with_fosta(fosta)
                })
                .unwrap(),
            )),
        }
    }

    #[inline]
    fn step(&mut self, s: &Sample) -> f64 {
        let c = match self {
            AnyRust::Pid(c) => c.step(s),
            AnyRust::Smc(c) => c.step(s),
            AnyRust::Fosta(c) => c.step(s),
            AnyRust::AnnFsa(c) => c.step(s),
        };
        c.expect("controller step").current
    }

    fn reset(&mut self) {
        match self {
            AnyRust::Pid(c) => c.reset(),
            AnyRust::Smc(c) => c.reset(),
            AnyRust::Fosta(c) => c.reset(),
            AnyRust::AnnFsa(c) => c.reset(),
        }
    }
}

// ------------------------------------------------------------------ FMU instances

/// A controller instance with `algorithm`, initialized at t = 0 without stop time.
fn controller_slave(fmu: &Fmu, algorithm: i32) -> Slave<'_> {
    let mut s = fmu.instantiate("controller", false).unwrap();
    init_controller(&mut s, fmu, algorithm);
    s
}

fn init_controller(s: &mut Slave<'_>, fmu: &Fmu, algorithm: i32) {
    let (_, vr) = fmu.variable("algorithm").unwrap();
    s.set_integer(&[vr], &[algorithm]).unwrap();
    s.setup_experiment(0.0, None).unwrap();
    s.enter_initialization_mode().unwrap();
    s.exit_initialization_mode().unwrap();
}

fn init(s: &mut Slave<'_>) {
    s.setup_experiment(0.0, None).unwrap();
    s.enter_initialization_mode().unwrap();
    s.exit_initialization_mode().unwrap();
}

/// Runs `iters` calls of `step(state, k)`, k the sample index within the scan, and
/// `reset(state)` (untimed) whenever a scan of `len` samples is complete. Returns the time of
/// the steps only.
fn timed_scans<S>(
    iters: u64,
    k: &mut usize,
    len: usize,
    state: &mut S,
    mut step: impl FnMut(&mut S, usize),
    mut reset: impl FnMut(&mut S),
) -> Duration {
    let mut total = Duration::ZERO;
    let mut left = iters;
    while left > 0 {
        if *k == len {
            reset(state);
            *k = 0;
        }
        let batch = left.min((len - *k) as u64) as usize;
        let start = Instant::now();
        for i in *k..*k + batch {
            step(state, i);
        }
        total += start.elapsed();
        *k += batch;
        left -= batch as u64;
    }
    total
}

/// The FMU's currents against the pure-Rust controller's for the first `n` samples.
fn check_same_currents(fmu: &Fmu, algorithm: i32, name: &str, samples: &[Sample], n: usize) {
    let ins = [
        fmu.real("position_measured").unwrap(),
        fmu.real("reference_position").unwrap(),
        fmu.real("reference_velocity").unwrap(),
        fmu.real("reference_acceleration").unwrap(),
    ];
    let out = [fmu.real("current").unwrap()];
    let mut slave = controller_slave(fmu, algorithm);
    let mut rust = AnyRust::new(algorithm);
    let mut u = [0.0];
    for (k, s) in samples.iter().take(n).enumerate() {
        slave.set_real(&ins, &inputs(s)).unwrap();
        slave.do_step(k as f64 * T, T).unwrap();
        slave.get_real(&out, &mut u).unwrap();
        let r = rust.step(s);
        if u[0].to_bits() != r.to_bits() {
            eprintln!(
                "WARNING {name}: the FMU and the pure-Rust controller differ at sample {k} ({} vs {r}): \
                 benches/fmi.rs no longer builds the controller with the FMU's parameters",
                u[0]
            );
            return;
        }
    }
}

// ------------------------------------------------------------------ benchmarks

fn controllers(c: &mut Criterion, dir: &Path, samples: &[Sample]) {
    let fmu = Fmu::open(&dir.join("WaferStageController.fmu")).unwrap();
    let ins = [
        fmu.real("position_measured").unwrap(),
        fmu.real("reference_position").unwrap(),
        fmu.real("reference_velocity").unwrap(),
        fmu.real("reference_acceleration").unwrap(),
    ];
    let out = [fmu.real("current").unwrap()];
    let values: Vec<[f64; 4]> = samples.iter().map(inputs).collect();
    let len = samples.len();
    for (name, alg) in ALGORITHMS {
        check_same_currents(&fmu, alg, name, samples, 2000);
    }

    let mut group = c.benchmark_group("controller_rust");
    group.warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));
    for (name, alg) in ALGORITHMS {
        let mut ctrl = AnyRust::new(alg);
        let mut k = 0;
        group.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter_custom(|iters| {
                timed_scans(
                    iters,
                    &mut k,
                    len,
                    &mut ctrl,
                    |c, i| {
                        black_box(c.step(black_box(&samples[i])));
                    },
                    |c| c.reset(),
                )
            })
        });
    }
    group.finish();

    let mut group = c.benchmark_group("controller_capi");
    group.warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));
    for (name, alg) in ALGORITHMS {
        let mut slave = controller_slave(&fmu, alg);
        let mut k = 0;
        group.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter_custom(|iters| {
                timed_scans(
                    iters,
                    &mut k,
                    len,
                    &mut slave,
                    |s, i| {
                        let mut u = [0.0];
                        s.set_real(&ins, black_box(&values[i])).unwrap();
                        s.do_step(i as f64 * T, T).unwrap();
                        s.get_real(&out, &mut u).unwrap();
                        black_box(u[0]);
                    },
                    |s| {
                        s.reset().unwrap();
                        init_controller(s, &fmu, alg);
                    },
                )
            })
        });
    }
    group.finish();
}

fn models(c: &mut Criterion, dir: &Path, scan_len: usize) {
    let mut group = c.benchmark_group("model_capi");
    group.warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));

    let plant = Fmu::open(&dir.join("WaferStagePlant.fmu")).unwrap();
    let current = [plant.real("current").unwrap()];
    let mut slave = plant.instantiate("plant", false).unwrap();
    init(&mut slave);
    let mut k = 0;
    group.bench_function("plant_doStep", |b| {
        b.iter_custom(|iters| {
            timed_scans(
                iters,
                &mut k,
                scan_len,
                &mut slave,
                |s, i| {
                    if i % 16 == 0 {
                        let u = 0.5 * (2.0 * std::f64::consts::PI * 2.0 * i as f64 * T).sin();
                        s.set_real(&current, &[u]).unwrap();
                    }
                    s.do_step(i as f64 * T, T).unwrap();
                },
                |s| {
                    s.reset().unwrap();
                    init(s);
                },
            )
        })
    });
    drop(slave);

    let traj = Fmu::open(&dir.join("ScanTrajectory.fmu")).unwrap();
    let mut slave = traj.instantiate("trajectory", false).unwrap();
    init(&mut slave);
    let mut k = 0;
    group.bench_function("trajectory_doStep", |b| {
        b.iter_custom(|iters| {
            timed_scans(
                iters,
                &mut k,
                scan_len,
                &mut slave,
                |s, i| s.do_step(i as f64 * T, T).unwrap(),
                |s| {
                    s.reset().unwrap();
                    init(s);
                },
            )
        })
    });
    drop(slave);
    group.finish();
}

fn closed_loop(c: &mut Criterion, dir: &Path, scan_len: usize) {
    let fmus = LoopFmus::open(dir).unwrap();
    let setup = LoopSetup::default();
    let trace = simulate(&fmus, &setup).unwrap();
    assert_eq!(trace.time.len(), scan_len + 1, "the scan has {scan_len} steps");
    let mut group = c.benchmark_group("closed_loop");
    group.sample_size(20).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(4));
    group.bench_function("native_scan", |b| b.iter(|| black_box(simulate(&fmus, &setup).unwrap())));

    // The same loop composed inside one FMU: one fmi2DoStep over the whole scan, so no
    // C-API call per step (when the archive is there).
    let path = dir.join("WaferStageTestbed.fmu");
    if path.is_file() {
        let testbed = Fmu::open(&path).unwrap();
        let rms = testbed.real("rms_error").unwrap();
        let stop = scan_len as f64 * T;
        let run = || {
            let mut s = testbed.instantiate("testbed", false).unwrap();
            s.setup_experiment(0.0, Some(stop)).unwrap();
            s.enter_initialization_mode().unwrap();
            s.exit_initialization_mode().unwrap();
            s.do_step(0.0, stop).unwrap();
            let mut e = [0.0];
            s.get_real(&[rms], &mut e).unwrap();
            s.terminate().unwrap();
            e[0]
        };
        let native = trace.summary().rms_error;
        let e = run();
        if (e - native).abs() > 1e-12 * native {
            eprintln!("WARNING: WaferStageTestbed RMS error {e} differs from the native loop's {native}");
        }
        group.bench_function("testbed_scan", |b| b.iter(|| black_box(run())));
    }
    group.finish();

    // The plant given as --plant: its Model Exchange interface integrated by the master
    // (DOPRI5 / DOP853 / Radau IIA at the default tolerances, events at every input change and sensor
    // sample) against its co-simulation (DOPRI5 inside each doStep), both with the FMU's
    // logging on as for any --plant.
    let plant = dir.join("WaferStagePlant.fmu");
    let kind = |interface| {
        let options = PlantOptions { interface: Some(interface), ..Default::default() };
        LoopFmus::with_plant_options(dir, &plant, PlantMap::ours(), options).unwrap()
    };
    let (cs, me) = (kind(Interface::CoSimulation), kind(Interface::ModelExchange));
    let mut group = c.benchmark_group("closed_loop_plant");
    group.sample_size(10).warm_up_time(Duration::from_millis(300)).measurement_time(Duration::from_secs(3));
    group.bench_function("co_simulation", |b| b.iter(|| black_box(simulate(&cs, &setup).unwrap())));
    group.bench_function("model_exchange", |b| b.iter(|| black_box(simulate(&me, &setup).unwrap())));
    group.finish();
}

// ------------------------------------------------------------------ interleaved pairs

/// Each controller in pure Rust and through the C API, bursts of `burst` samples of the same
/// stream, interleaved. Returns the JSON object {ALG: {rust_ns, capi_ns, ratio}}.
fn paired_controllers(dir: &Path, samples: &[Sample], rounds: usize, burst: u64) -> String {
    let fmu = Fmu::open(&dir.join("WaferStageController.fmu")).unwrap();
    let ins = [
        fmu.real("position_measured").unwrap(),
        fmu.real("reference_position").unwrap(),
        fmu.real("reference_velocity").unwrap(),
        fmu.real("reference_acceleration").unwrap(),
    ];
    let out = [fmu.real("current").unwrap()];
    let values: Vec<[f64; 4]> = samples.iter().map(inputs).collect();
    let len = samples.len();
    let mut rows = Vec::new();
    for (name, alg) in ALGORITHMS {
        let mut ctrl = AnyRust::new(alg);
        let mut slave = controller_slave(&fmu, alg);
        let (mut kr, mut kc) = (0, 0);
        let r = paired(
            rounds,
            || {
                let d = timed_scans(
                    burst,
                    &mut kr,
                    len,
                    &mut ctrl,
                    |c, i| {
                        black_box(c.step(black_box(&samples[i])));
                    },
                    |c| c.reset(),
                );
                (d, burst)
            },
            || {
                let d = timed_scans(
                    burst,
                    &mut kc,
                    len,
                    &mut slave,
                    |s, i| {
                        let mut u = [0.0];
                        s.set_real(&ins, black_box(&values[i])).unwrap();
                        s.do_step(i as f64 * T, T).unwrap();
                        s.get_real(&out, &mut u).unwrap();
                        black_box(u[0]);
                    },
                    |s| {
                        s.reset().unwrap();
                        init_controller(s, &fmu, alg);
                    },
                );
                (d, burst)
            },
        );
        println!(
            "interleaved: {name:<8} pure Rust {:6.1} ns, C API {:6.1} ns per sample: ratio {:.3} \
             (median of {rounds} rounds of {burst})",
            r[0], r[1], r[2]
        );
        rows.push(format!(
            "\"{name}\": {{\"rust_ns\": {}, \"capi_ns\": {}, \"ratio\": {}}}",
            r[0], r[1], r[2]
        ));
    }
    format!("{{{}}}", rows.join(", "))
}

/// The full scan with the project's plant as Model Exchange and as co-simulation (both
/// through `--plant`, logging on), one scan of each per round, interleaved. Returns the
/// JSON object {me_ns, cs_ns, ratio} (ns per scan, the median ratio me / cs).
fn paired_plant_kinds(dir: &Path, rounds: usize) -> String {
    let setup = LoopSetup::default();
    let plant = dir.join("WaferStagePlant.fmu");
    let kind = |interface| {
        let options = PlantOptions { interface: Some(interface), ..Default::default() };
        LoopFmus::with_plant_options(dir, &plant, PlantMap::ours(), options).unwrap()
    };
    let (cs, me) = (kind(Interface::CoSimulation), kind(Interface::ModelExchange));
    let scan = |fmus: &LoopFmus| {
        let t0 = Instant::now();
        black_box(simulate(fmus, &setup).unwrap());
        (t0.elapsed(), 1)
    };
    let r = paired(rounds, || scan(&cs), || scan(&me));
    println!(
        "interleaved: full scan, the plant as Model Exchange {:.2} ms, as co-simulation {:.2} ms: ratio {:.3} \
         (median of {rounds} rounds)",
        r[1] * 1e-6,
        r[0] * 1e-6,
        r[2]
    );
    format!("{{\"me_ns\": {}, \"cs_ns\": {}, \"ratio\": {}}}", r[1], r[0], r[2])
}

// ------------------------------------------------------------------ main

fn bench(c: &mut Criterion, dir: &Path, samples: &[Sample]) {
    controllers(c, dir, samples);
    models(c, dir, samples.len());
    closed_loop(c, dir, samples.len());
}

/// criterion's main, then the interleaved pairs (`--bench` without a filter, or the filter
/// `paired`; a tiny run in test mode). With `WAFER_BENCH_OUT=DIR` they are also written to
/// DIR/paired_fmi.json.
fn main() {
    let (dir, _tmp) = archives();
    let samples = stream();
    let mut c = Criterion::default().configure_from_args();
    bench(&mut c, &dir, &samples);
    c.final_summary();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let bench_mode = args.iter().any(|a| a == "--bench");
    let filters: Vec<&String> = args.iter().filter(|a| !a.starts_with('-')).collect();
    if filters.iter().any(|f| !"paired".contains(f.as_str())) {
        return;
    }
    let (controllers, kinds) = if bench_mode {
        (paired_controllers(&dir, &samples, 2000, 1000), paired_plant_kinds(&dir, 61))
    } else {
        (paired_controllers(&dir, &samples, 2, 10), paired_plant_kinds(&dir, 2))
    };
    // The controllers by name, and the plant's two interfaces under "plant_kinds".
    let json =
        format!("{}, \"plant_kinds\": {kinds}}}", controllers.strip_suffix('}').unwrap_or(&controllers));
    if let (true, Some(out)) = (bench_mode, std::env::var_os("WAFER_BENCH_OUT")) {
        std::fs::write(Path::new(&out).join("paired_fmi.json"), json).unwrap();
    }
}
