//! Every kind of `--plant`: FMI 2.0 and 3.0, Co-Simulation and Model Exchange.
//!
//! * An FMI 3.0 Co-Simulation plant gives the FMI 2.0 Co-Simulation plant's traces bit for
//!   bit (library and CLI).
//! * Our `WaferStagePlant` run as Model Exchange (FMI 2.0 and 3.0; integrated by the
//!   master with DOPRI5 / DOP853 / Radau IIA at the default tolerances, its sensor sampled by time events),
//!   with noise and quantization off, follows the co-simulation of the same plant (DOPRI5
//!   at 1e-13 m inside the FMU): position within 1e-10 m at every point and RMS error
//!   within 1e-6 relative, over the whole scan for PID and SMC and over the first 0.5 s for
//!   all four algorithms (FOSTA's and ANN-FSA's loops amplify differences of 1e-13 m to
//!   1e-7 m and more later in the scan: the co-simulation plant at two integrator
//!   tolerances differs as much, asserted below).
//! * `tune` runs with Model Exchange and FMI 3.0 plants and improves on its start.
//! * Bad plants, mappings, interfaces and tolerances are refused before anything runs or
//!   is written, each kind with its message; `export --ssp` takes FMI 2.0 Co-Simulation
//!   plants only and says which plants `simulate --plant` runs.

mod common;

use common::export;
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use wafer_fmu::description::{FmiVersion, Start};
use wafer_fmu::trajectory::{Trajectory, TrajectoryParams};
use wafer_fmu_tools::experiment::tune;
use wafer_fmu_tools::export::config::Config;
use wafer_fmu_tools::import::any::AnyFmu;
use wafer_fmu_tools::import::description::Interface;
use wafer_fmu_tools::master::solver::Tolerances;
use wafer_fmu_tools::master::{simulate, LoopFmus, LoopSetup, PlantMap, PlantOptions, Trace};

const REPO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
const PLANT: &str = "WaferStagePlant.fmu";

/// The loop of `dir` with `plant` run through `interface`.
fn with(dir: &Path, plant: &Path, interface: Interface) -> LoopFmus {
    let options = PlantOptions { interface: Some(interface), ..Default::default() };
    LoopFmus::with_plant_options(dir, plant, PlantMap::ours(), options).unwrap()
}

/// Noise and quantization off: the measured position is the true one.
fn setup(algorithm: i32, stop: Option<f64>) -> LoopSetup {
    let mut s = LoopSetup { stop, ..LoopSetup::default() };
    s.controller.insert("algorithm".into(), Start::Integer(algorithm));
    s.plant.insert("sensor_noise".into(), Start::Real(0.0));
    s.plant.insert("sensor_resolution".into(), Start::Real(0.0));
    s
}

fn assert_bits(a: &Trace, b: &Trace, what: &str) {
    for (name, x, y) in [
        ("measured", &a.measured, &b.measured),
        ("position", &a.position, &b.position),
        ("current", &a.current, &b.current),
        ("error", &a.error, &b.error),
    ] {
        assert_eq!(x.len(), y.len(), "{what}: {name}");
        if let Some(k) = (0..x.len()).find(|&k| x[k].to_bits() != y[k].to_bits()) {
            panic!("{what}: {name}[{k}] = {:e} but {:e}", x[k], y[k]);
        }
    }
}

/// The largest |position difference| [m] and the relative difference of the RMS errors.
fn distance(a: &Trace, b: &Trace) -> (f64, f64) {
    assert_eq!(a.time, b.time);
    let dp = a.position.iter().zip(&b.position).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    let dm = a.measured.iter().zip(&b.measured).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    let (ra, rb) = (a.summary().rms_error, b.summary().rms_error);
    (dp.max(dm), (ra - rb).abs() / ra)
}

#[test]
fn an_fmi3_co_simulation_plant_gives_the_fmi2_plants_traces_bit_for_bit() {
    let (d2, d3) = (export(FmiVersion::V2), export(FmiVersion::V3));
    let f2 = with(d2.path(), &d2.path().join(PLANT), Interface::CoSimulation);
    let f3 = with(d2.path(), &d3.path().join(PLANT), Interface::CoSimulation);
    assert!(matches!(f3.plant, AnyFmu::V3(_)) && matches!(f3.controller, AnyFmu::V2(_)));
    assert_eq!(f3.plant_summary(), "WaferStagePlant, FMI 3.0 Co-Simulation");
    for algorithm in 1..=4 {
        let mut s = setup(algorithm, Some(0.4));
        s.plant.insert("noise_seed".into(), Start::Integer(3));
        s.plant.remove("sensor_noise");
        assert_bits(
            &simulate(&f2, &s).unwrap(),
            &simulate(&f3, &s).unwrap(),
            &format!("algorithm {algorithm}"),
        );
    }
    // The default interface of an archive with both is Co-Simulation.
    let f = LoopFmus::with_plant(d2.path(), &d3.path().join(PLANT), PlantMap::ours()).unwrap();
    assert_eq!(f.plant.interface(), Interface::CoSimulation);
}

#[test]
fn a_model_exchange_plant_follows_the_co_simulation_of_the_same_plant() {
    let (d2, d3) = (export(FmiVersion::V2), export(FmiVersion::V3));
    let cs = with(d2.path(), &d2.path().join(PLANT), Interface::CoSimulation);
    let me2 = with(d2.path(), &d2.path().join(PLANT), Interface::ModelExchange);
    let me3 = with(d2.path(), &d3.path().join(PLANT), Interface::ModelExchange);
    assert_eq!(me2.plant_options.tolerances, Tolerances { rtol: 1e-11, atol: 1e-13 });
    assert_eq!(
        me3.plant_summary(),
        "WaferStagePlant, FMI 3.0 Model Exchange (integrated by DOPRI5 / DOP853 / Radau IIA, rtol 1e-11, atol 1e-13)"
    );
    let mut cases: Vec<(i32, Option<f64>)> = vec![(1, None), (2, None)];
    cases.extend((1..=4).map(|a| (a, Some(0.5))));
    for (algorithm, stop) in cases {
        let s = setup(algorithm, stop);
        let reference = simulate(&cs, &s).unwrap();
        if stop.is_none() {
            assert!(reference.position.iter().any(|p| p.abs() > 0.039), "the scan travels 40 mm");
        }
        for (label, me) in [("FMI 2.0", &me2), ("FMI 3.0", &me3)] {
            let t = simulate(me, &s).unwrap();
            let (dp, drms) = distance(&reference, &t);
            println!("algorithm {algorithm}, {stop:?} s, {label} ME: position within {dp:.2e} m, RMS within {drms:.2e}");
            assert!(dp < 1e-10, "algorithm {algorithm}, {label}: position differs by {dp:e} m");
            assert!(drms < 1e-6, "algorithm {algorithm}, {label}: RMS differs by {drms:e}");
        }
    }
    // FOSTA's loop over the whole scan amplifies 1e-13 m: the co-simulation plant with
    // two integrator tolerances differs by more than the Model Exchange bound.
    let mut tight = setup(3, None);
    tight.plant.insert("integrator_tolerance".into(), Start::Real(1e-15));
    let (dp, _) = distance(&simulate(&cs, &setup(3, None)).unwrap(), &simulate(&cs, &tight).unwrap());
    assert!(dp > 1e-10, "FOSTA: the co-simulation plant at 1e-13 and 1e-15 differs by only {dp:e} m");
}

#[test]
fn tighter_tolerances_bring_the_model_exchange_plant_closer() {
    let d2 = export(FmiVersion::V2);
    let cs = with(d2.path(), &d2.path().join(PLANT), Interface::CoSimulation);
    let s = setup(1, Some(2.0));
    let reference = simulate(&cs, &s).unwrap();
    let mut last = f64::INFINITY;
    for (rtol, atol) in [(1e-8, 1e-10), (1e-10, 1e-12), (1e-12, 1e-14)] {
        let options = PlantOptions {
            interface: Some(Interface::ModelExchange),
            tolerances: Tolerances::new(rtol, atol).unwrap(),
        };
        let me = LoopFmus::with_plant_options(d2.path(), &d2.path().join(PLANT), PlantMap::ours(), options)
            .unwrap();
        let (dp, _) = distance(&reference, &simulate(&me, &s).unwrap());
        println!("rtol {rtol:e}, atol {atol:e}: position within {dp:.2e} m");
        assert!(dp < last, "rtol {rtol}: {dp:e} m, not below {last:e} m");
        last = dp;
    }
    assert!(last < 1e-11, "{last:e}");
}

/// A copy of `archive` with its description edited and the entries under `drop` left out.
fn rewritten(archive: &Path, out: &Path, edit: impl Fn(&str) -> String, drop: Option<&str>) -> PathBuf {
    let mut src = zip::ZipArchive::new(std::fs::File::open(archive).unwrap()).unwrap();
    let mut dst = zip::ZipWriter::new(std::fs::File::create(out).unwrap());
    for i in 0..src.len() {
        let mut f = src.by_index(i).unwrap();
        let name = f.name().unwrap().into_owned();
        if drop.is_some_and(|d| name.starts_with(d)) {
            continue;
        }
        let mut data = Vec::new();
        f.read_to_end(&mut data).unwrap();
        if name == "modelDescription.xml" {
            let xml = String::from_utf8(data).unwrap();
            let edited = edit(&xml);
            data = edited.into_bytes();
        }
        dst.start_file(name, zip::write::SimpleFileOptions::default()).unwrap();
        dst.write_all(&data).unwrap();
    }
    dst.finish().unwrap();
    out.to_path_buf()
}

/// The description without its `<CoSimulation .../>` element (Model Exchange only).
fn without_co_simulation(xml: &str) -> String {
    let start = xml.find("<CoSimulation").unwrap();
    let end = start + xml[start..].find("/>").unwrap() + 2;
    format!("{}{}", &xml[..start], &xml[end..])
}

/// The description without its `<ModelExchange .../>` element (Co-Simulation only).
fn without_model_exchange(xml: &str) -> String {
    let start = xml.find("<ModelExchange").unwrap();
    let end = start + xml[start..].find("/>").unwrap() + 2;
    format!("{}{}", &xml[..start], &xml[end..])
}

fn wafer(args: &[&str], extra: &[&Path]) -> Output {
    let mut c = Command::new(PathBuf::from(env!("CARGO_BIN_EXE_wafer-fmu")));
    c.current_dir(REPO).args(args);
    for p in extra {
        c.arg(p);
    }
    c.output().unwrap()
}

#[test]
fn the_simulate_command_says_which_interface_it_took_and_runs_model_exchange_only_archives() {
    let (d2, d3) = (export(FmiVersion::V2), export(FmiVersion::V3));
    let tmp = tempfile::tempdir().unwrap();
    let me_only =
        rewritten(&d3.path().join(PLANT), &tmp.path().join("StageME.fmu"), without_co_simulation, None);
    let run = |plant: &Path, more: &[&str], csv: &str| {
        let csv = tmp.path().join(csv);
        let mut args = vec!["simulate", "--stop", "0.3", "--plant-set", "sensor_noise=0", "--plant-set"];
        args.extend(["sensor_resolution=0", "--fmus"]);
        let out = Command::new(PathBuf::from(env!("CARGO_BIN_EXE_wafer-fmu")))
            .current_dir(REPO)
            .args(&args)
            .arg(d2.path())
            .args(more)
            .arg("--plant")
            .arg(plant)
            .arg("--csv")
            .arg(&csv)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        (String::from_utf8_lossy(&out.stderr).into_owned(), std::fs::read_to_string(csv).unwrap())
    };
    let (e, cs) = run(&d3.path().join(PLANT), &[], "cs.csv");
    assert!(e.contains("plant: WaferStagePlant.fmu, FMI 3.0 Co-Simulation"), "{e}");
    let (e, me) = run(&me_only, &[], "me.csv");
    assert!(
        e.contains(
            "plant: StageME.fmu, FMI 3.0 Model Exchange (integrated by DOPRI5 / DOP853 / Radau IIA, rtol 1e-11, atol 1e-13)"
        ),
        "{e}"
    );
    let (e, me2) =
        run(&d2.path().join(PLANT), &["--plant-interface", "me", "--plant-rtol", "1e-9"], "me2.csv");
    assert!(
        e.contains(
            "FMI 2.0 Model Exchange (integrated by DOPRI5 / DOP853 / Radau IIA, rtol 1e-9, atol 1e-13)"
        ),
        "{e}"
    );
    assert_eq!(cs.lines().count(), 302);
    assert_eq!(me.lines().count(), 302);
    assert_ne!(me, cs);
    assert_ne!(me2, me);
}

#[test]
fn bad_plants_interfaces_mappings_and_tolerances_are_refused_before_anything_runs() {
    let (d2, d3) = (export(FmiVersion::V2), export(FmiVersion::V3));
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();
    let p3 = d3.path().join(PLANT);
    let me_only = rewritten(&p3, &t.join("StageME.fmu"), without_co_simulation, None);
    let cs_only = rewritten(&d2.path().join(PLANT), &t.join("StageCS.fmu"), without_model_exchange, None);
    let me_no_binary = rewritten(
        &d2.path().join(PLANT),
        &t.join("NoBinary.fmu"),
        without_co_simulation,
        Some("binaries/linux64/"),
    );
    let float32_position = rewritten(
        &p3,
        &t.join("Float32.fmu"),
        |x| x.replace("<Float64 name=\"position\" ", "<Float32 name=\"position\" "),
        None,
    );
    let float32_current = rewritten(
        &p3,
        &t.join("Float32Current.fmu"),
        |x| x.replace("<Float64 name=\"current\" ", "<Float32 name=\"current\" "),
        None,
    );
    let int32_current = rewritten(
        &p3,
        &t.join("Int32.fmu"),
        |x| x.replace("<Float64 name=\"current\" ", "<Int32 name=\"current\" "),
        None,
    );
    let csv = t.join("never.csv");
    let cases: Vec<(&Path, Vec<&str>, Vec<&str>)> = vec![
        (
            &me_no_binary,
            vec![],
            vec![
                "WaferStagePlant has no binary for this platform: expected binaries/linux64/WaferStagePlant.so",
                "it has binaries for: none",
            ],
        ),
        (
            &float32_position,
            vec![],
            vec![
                "--map position=position: position is of type Float32",
                "role position needs a Float64 output (a Float32 resolves only about 3e-8 m at 0.3 m)",
                "its outputs: position_measured (Float64 [m]), position (Float32 [m])",
            ],
        ),
        (
            &int32_current,
            vec![],
            vec![
                "--map current=current: current is of type Int32; role current needs a Float64 or Float32 input",
                "its outputs: position_measured (Float64 [m])",
            ],
        ),
        (
            &me_only,
            vec!["--plant-interface", "cs"],
            vec![
                "--plant-interface cs: WaferStagePlant offers no FMI 3.0 Co-Simulation interface",
                "it declares Model Exchange (use --plant-interface me, or leave it out)",
            ],
        ),
        (
            &cs_only,
            vec!["--plant-interface", "me"],
            vec![
                "--plant-interface me: WaferStagePlant offers no FMI 2.0 Model Exchange interface",
                "it declares Co-Simulation (use --plant-interface cs)",
            ],
        ),
        (&p3, vec!["--plant-interface", "both"], vec!["--plant-interface both: expected cs (Co-Simulation) or me"]),
        (&p3, vec!["--plant-rtol", "0"], vec!["--plant-rtol 0: expected a finite number greater than 0 and less than 1"]),
        (&p3, vec!["--plant-rtol", "1"], vec!["--plant-rtol 1: expected a finite number greater than 0 and less than 1"]),
        (&p3, vec!["--plant-rtol", "NaN"], vec!["--plant-rtol NaN: expected"]),
        (&p3, vec!["--plant-atol=-1e-9"], vec!["--plant-atol -1e-9: expected a finite number greater than 0"]),
        (&p3, vec!["--plant-atol", "inf"], vec!["--plant-atol inf: expected a finite number greater than 0"]),
        (
            &p3,
            vec!["--map", "current=current", "--map", "position_measured=mass"],
            vec!["mass is a parameter of the plant; role position_measured needs a Float64 output"],
        ),
    ];
    for (plant, more, parts) in &cases {
        let mut args = vec!["simulate", "--stop", "0.1"];
        args.extend(more.iter().copied());
        let out = wafer(
            &args,
            &[Path::new("--fmus"), d2.path(), Path::new("--plant"), plant, Path::new("--csv"), &csv],
        );
        let e = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{}: {more:?} ran", plant.display());
        for part in parts {
            assert!(e.contains(part), "{part:?} not in {e}");
        }
        assert!(!e.contains("plant: "), "{more:?}: the plant was loaded before the refusal: {e}");
        assert!(!csv.exists(), "{more:?}: a CSV was written");
    }
    // A Float32 current is taken (set with fmi3SetFloat32; the binary is the Float64
    // plant, so only the check and the refusal of the FMU matter here).
    let (d, _) =
        LoopFmus::check_plant_as(&float32_current, &PlantMap::ours(), Some(Interface::ModelExchange))
            .unwrap();
    assert_eq!(d.variable("current").unwrap().type_name, "Float32");
    // The tolerances outside the CLI.
    assert!(Tolerances::new(1e-6, 0.0).is_err() && Tolerances::new(f64::INFINITY, 1e-9).is_err());
}

#[test]
fn export_ssp_refuses_plants_an_ssp_master_cannot_run_and_names_the_ones_it_takes() {
    let (d2, d3) = (export(FmiVersion::V2), export(FmiVersion::V3));
    let tmp = tempfile::tempdir().unwrap();
    let me_only =
        rewritten(&d2.path().join(PLANT), &tmp.path().join("StageME.fmu"), without_co_simulation, None);
    let out_dir = tmp.path().join("out");
    for (plant, what) in [
        (d3.path().join(PLANT), "WaferStagePlant is FMI 3.0 Co-Simulation and Model Exchange"),
        (me_only, "WaferStagePlant is FMI 2.0 Model Exchange"),
    ] {
        let out = wafer(&["export", "--ssp", "--out"], &[&out_dir, Path::new("--plant"), &plant]);
        let e = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        for part in [
            what,
            "export --ssp takes an FMI 2.0 Co-Simulation plant (what an SSP 1.0 master runs)",
            "simulate --plant and tune --plant run FMI 2.0 and 3.0 Co-Simulation and Model Exchange plants",
        ] {
            assert!(e.contains(part), "{part:?} not in {e}");
        }
        assert!(!out_dir.exists(), "export wrote {}", out_dir.display());
    }
    let out = wafer(&["export", "--ssp", "--plant-interface", "me", "--out"], &[&out_dir]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("export --ssp takes FMI 2.0 Co-Simulation plants only")
    );
}

#[test]
fn tune_runs_with_model_exchange_and_fmi3_plants() {
    let (d2, d3) = (export(FmiVersion::V2), export(FmiVersion::V3));
    let traj = Trajectory::new(TrajectoryParams::default()).unwrap();
    let start = BTreeMap::from([("pid_crossover_frequency".to_string(), 5.0)]);
    let mut base = LoopSetup::default();
    base.plant.insert("sensor_noise".into(), Start::Real(0.0));
    for (plant, interface, label) in [
        (
            d2.path().join(PLANT),
            Interface::ModelExchange,
            "WaferStagePlant, FMI 2.0 Model Exchange (integrated by DOPRI5 / DOP853 / Radau IIA",
        ),
        (d3.path().join(PLANT), Interface::CoSimulation, "WaferStagePlant, FMI 3.0 Co-Simulation as set up"),
        (d3.path().join(PLANT), Interface::ModelExchange, "WaferStagePlant, FMI 3.0 Model Exchange"),
    ] {
        let fmus = with(d2.path(), &plant, interface);
        let t = tune::tune(&fmus, &traj, "PID", &start, base.clone(), 4, Box::new(|_, _| {})).unwrap();
        assert!(t.cost < t.start_cost, "{label}: {} -> {}", t.start_cost, t.cost);
        assert!(t.plants.contains(label), "{label:?} not in {}", t.plants);
        Config::parse(&tune::preset_toml(&t), "preset").unwrap();
    }
}

/// With logging on, a host asks an FMU that declares the standard's status categories for
/// those only, once it is instantiated: the plant's lifecycle and call traces (logEvents,
/// logCalls) from then on are neither formatted nor kept, and a refusal still comes with
/// the FMU's message.
#[test]
fn logging_on_asks_for_the_status_categories_only() {
    for version in [FmiVersion::V2, FmiVersion::V3] {
        let dir = export(version);
        let fmu = AnyFmu::open_as(&dir.path().join(PLANT), Interface::ModelExchange).unwrap();
        assert_eq!(
            fmu.description().status_log_categories(),
            ["logStatusError", "logStatusWarning"],
            "{version:?}: {:?}",
            fmu.description().log_categories
        );
        let mut s = fmu.instantiate("plant", true).unwrap();
        let instantiated = s.messages();
        assert_eq!(instantiated.len(), 1, "{version:?}: {instantiated:?}");
        assert!(instantiated[0].contains("instantiated"), "{version:?}: {instantiated:?}");
        s.enter_initialization_mode(0.0, Some(1.0)).unwrap();
        s.exit_initialization_mode().unwrap();
        s.update_discrete_states().unwrap();
        s.enter_continuous_time_mode().unwrap();
        assert_eq!(s.messages(), instantiated, "{version:?}: no traces after instantiation");
        let e = s.set_time(f64::NAN).unwrap_err().0;
        assert!(e.contains("time = NaN; expected a finite number"), "{version:?}: {e}");
        assert_eq!(s.messages().len(), 2, "{version:?}: {:?}", s.messages());
    }
}

/// A plant archive of a few hundred kB that would unpack to 300 MiB (a resource of zeros) is
/// refused before anything is unpacked or run, with the sizes and how to raise the limits;
/// with `--max-unpacked` raised it runs.
#[test]
fn an_archive_that_would_unpack_beyond_the_limits_is_refused() {
    let dist = export(FmiVersion::V2);
    let tmp = tempfile::tempdir().unwrap();
    let bomb = tmp.path().join("Bomb.fmu");
    {
        let mut src = zip::ZipArchive::new(std::fs::File::open(dist.path().join(PLANT)).unwrap()).unwrap();
        let mut dst = zip::ZipWriter::new(std::fs::File::create(&bomb).unwrap());
        for i in 0..src.len() {
            let f = src.by_index_raw(i).unwrap();
            dst.raw_copy_file(f).unwrap();
        }
        let opts =
            zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
        dst.start_file("resources/zeros.bin", opts).unwrap();
        let chunk = vec![0u8; 1 << 20];
        for _ in 0..300 {
            dst.write_all(&chunk).unwrap();
        }
        dst.finish().unwrap();
    }
    let size = std::fs::metadata(&bomb).unwrap().len();
    assert!(size < 4 << 20, "{size} bytes");
    let csv = tmp.path().join("trace.csv");
    let args = ["simulate", "--stop", "0.01", "--fmus"];
    let out = wafer(&args, &[dist.path(), Path::new("--plant"), &bomb, Path::new("--csv"), &csv]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("entry \"resources/zeros.bin\" unpacks to 300.0 MiB (314572800 bytes), above the limit of 256.0 MiB"),
        "{err}"
    );
    assert!(err.contains("nothing was unpacked") && err.contains("--max-unpacked"), "{err}");
    assert!(!csv.exists(), "nothing written");
    let raised = ["--max-unpacked", "1G,512M", "simulate", "--stop", "0.01", "--fmus"];
    let out = wafer(&raised, &[dist.path(), Path::new("--plant"), &bomb, Path::new("--csv"), &csv]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let bad = wafer(&["--max-unpacked", "lots", "simulate"], &[]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("--max-unpacked \"lots\": expected a number of bytes")
    );
}
