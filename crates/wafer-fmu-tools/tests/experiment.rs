//! The experiment through the exported FMUs: the paper's ranking (claim 1 of
//! `docs/model.md` §6.3) on a shortened run, the files of the main job, and the tuner.

use std::collections::BTreeMap;
use std::process::Command;
use wafer_fmu::description::Start;
use wafer_fmu::trajectory::{Trajectory, TrajectoryParams};
use wafer_fmu_tools::experiment::{self, tune, ExperimentSpec};
use wafer_fmu_tools::export::config::Config;
use wafer_fmu_tools::import::host::Fmu;
use wafer_fmu_tools::master::{LoopFmus, LoopSetup};

fn exported() -> (tempfile::TempDir, LoopFmus) {
    let dir = tempfile::tempdir().unwrap();
    let lib = wafer_fmu_tools::export::find_library().unwrap();
    wafer_fmu_tools::export::export(&Config::default(), &lib, dir.path()).unwrap();
    let fmus = LoopFmus::open(dir.path()).unwrap();
    (dir, fmus)
}

/// The testbed FMU (the three components composed in one FMU, `tests/testbed.rs`: the
/// native master's trace bit for bit) run over `stop` with `setup`: its `rms_error`.
fn testbed_rms(dir: &std::path::Path, setup: &LoopSetup, stop: f64) -> f64 {
    let testbed = Fmu::open(&dir.join("WaferStageTestbed.fmu")).unwrap();
    let mut s = testbed.instantiate("testbed", false).unwrap();
    for (prefix, values) in
        [("trajectory", &setup.trajectory), ("controller", &setup.controller), ("plant", &setup.plant)]
    {
        for (name, value) in values {
            s.set_by_name(&format!("{prefix}.{name}"), *value).unwrap();
        }
    }
    s.setup_experiment(0.0, Some(stop)).unwrap();
    s.enter_initialization_mode().unwrap();
    s.exit_initialization_mode().unwrap();
    s.do_step(0.0, stop).unwrap();
    let mut v = [0.0];
    s.get_real(&[testbed.real("rms_error").unwrap()], &mut v).unwrap();
    v[0]
}

/// One seed, one back-and-forth scan, the default (uncertain) plant, the paper's gains:
/// ANN-FSA below FOSTA below PID and SMC in both cases, and every RMS equal to the one the
/// testbed FMU computes for the same run.
#[test]
fn paper_ranking_on_a_short_run() {
    let (dir, fmus) = exported();
    let traj = Trajectory::new(TrajectoryParams { cycles: 1, ..Default::default() }).unwrap();
    let base = LoopSetup {
        trajectory: BTreeMap::from([("cycles".to_string(), Start::Integer(1))]),
        ..Default::default()
    };
    let spec = ExperimentSpec { seeds: vec![1], base, gains: BTreeMap::new(), threads: 2 };
    let results = experiment::run(&fmus, &traj, &spec, &|_, _| {}).unwrap();
    assert_eq!(results.len(), 8);
    let rows = experiment::table(&results);
    let rms = |c: &str, case: u8| rows.iter().find(|r| r.controller == c && r.case == case).unwrap().rms_mean;
    // The table's RMS against an independent representation of the same loop: the testbed
    // FMU gives the same error trace bit for bit, so the two RMS values can differ only by
    // the rounding of their sums of n = 3549 squares (3.548 s), below n eps = 4e-13 relative
    // (measured: identical); 1e-12 relative.
    for (k, r) in results.iter().enumerate() {
        let c = experiment::CONTROLLERS.iter().position(|(name, _)| *name == r.controller).unwrap();
        let setup = experiment::setup_of(&spec, c, r.case, r.seed);
        let n = r.trace.as_ref().expect("the first seed's trace is kept").time.len() - 1;
        let want = testbed_rms(dir.path(), &setup, n as f64 * 1e-3);
        let got = rms(r.controller, r.case);
        assert!(
            (got / want - 1.0).abs() < 1e-12,
            "run {k}: {} case {}: the table's RMS {got} vs the testbed's {want}",
            r.controller,
            r.case
        );
    }
    for case in [1, 2] {
        let (pid, smc, fosta, ann) =
            (rms("PID", case), rms("SMC", case), rms("FOSTA", case), rms("ANN-FSA", case));
        // ANN-FSA leads FOSTA by a few % with the paper's gains (measured on this run: 5.4 %
        // in Case 1, 3.9 % in Case 2).
        assert!(ann < fosta && fosta < smc && fosta < pid, "case {case}: {pid} {smc} {fosta} {ann}");
    }
    assert!(experiment::claims(&rows)[0].1, "claim 1 should hold with the paper's gains");
}

/// The main job writes table1.csv with 8 rows and the metrics columns, and the figures.
#[test]
fn main_job_writes_table_and_figures() {
    let tmp = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_wafer-fmu"))
        .args(["run", "--seeds", "1", "--presets", "no-such-folder", "--out"])
        .arg(tmp.path().join("dist"))
        .arg("--results")
        .arg(tmp.path().join("results"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("| ANN-FSA | 2 |") && stdout.contains("claim 1"), "{stdout}");
    let csv = std::fs::read_to_string(tmp.path().join("results/table1.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        &header[..8],
        ["controller", "case", "rms_mean_um", "rms_std_um", "peak_um", "ma_um", "msd_um", "current_rms_a"]
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 8);
    for r in &rows {
        assert_eq!(r.len(), header.len());
        let rms: f64 = r[2].parse().unwrap();
        assert!(rms > 0.1 && rms < 100.0, "{r:?}");
    }
    for f in ["table1.md", "reference.png", "errors_case1.png", "errors_case2.png", "table1.png"] {
        let p = tmp.path().join("results").join(f);
        let bytes = std::fs::read(&p).unwrap();
        assert!(bytes.len() > 1000, "{f} is nearly empty");
        if f.ends_with(".png") {
            assert_eq!(&bytes[1..4], b"PNG", "{f} is not a PNG");
        }
    }
}

/// From a deliberately bad PID (f_c = 5 Hz), a few Nelder-Mead iterations improve the
/// worst-case RMS error by more than a factor 20, and the preset they write is accepted by
/// the exporter.
#[test]
fn tuner_improves_a_bad_pid() {
    let (_dir, fmus) = exported();
    let traj = Trajectory::new(TrajectoryParams::default()).unwrap();
    let start = BTreeMap::from([("pid_crossover_frequency".to_string(), 5.0)]);
    let t = tune::tune(&fmus, &traj, "PID", &start, LoopSetup::default(), 15, Box::new(|_, _| {})).unwrap();
    assert!(t.start_cost > 20.0 * t.cost, "{} -> {}", t.start_cost, t.cost);
    let fc = match t.gains["pid_crossover_frequency"] {
        Start::Real(x) => x,
        ref other => panic!("{other:?}"),
    };
    let pm = wafer_fmu::control::pid::PidParams { crossover_frequency: fc, ..Default::default() }
        .phase_margin(1.5)
        .unwrap();
    assert!(pm >= tune::PID_MIN_PHASE_MARGIN, "tuned PID keeps {pm} deg");
    Config::parse(&tune::preset_toml(&t), "preset").unwrap();
}

/// The main job as the README runs it (10 seeds, the paper's gains and the tuned presets):
/// it writes exactly the committed `results/` (tables and figures, byte for byte), and it
/// prints exactly the block the README shows, verdicts included. So a changed figure, a
/// flipped claim or a stale README fails here.
#[test]
fn main_job_reproduces_the_committed_results_and_the_readme() {
    // The repository root (this package is crates/wafer-fmu-tools).
    let repo = &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let tmp = tempfile::tempdir().unwrap();
    let (dist, results) = (tmp.path().join("dist"), tmp.path().join("results"));
    let out = Command::new(env!("CARGO_BIN_EXE_wafer-fmu"))
        .current_dir(repo)
        .args(["run", "--out"])
        .arg(&dist)
        .arg("--results")
        .arg(&results)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mut written: Vec<String> = std::fs::read_dir(&results)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    written.sort();
    assert_eq!(
        written,
        [
            "errors_case1.png",
            "errors_case2.png",
            "reference.png",
            "table1.csv",
            "table1.md",
            "table1.png",
            "table1_true_error.csv",
            "table1_tuned.csv"
        ]
    );
    for name in &written {
        assert!(
            std::fs::read(results.join(name)).unwrap() == std::fs::read(repo.join("results").join(name)).unwrap(),
            "results/{name} differs from what the main job writes: rerun `cargo run --release` and commit results/"
        );
    }
    let printed = String::from_utf8_lossy(&out.stdout)
        .replace(&format!("{}/", dist.display()), "dist/")
        .replace(&format!("{}/", results.display()), "results/");
    let readme = std::fs::read_to_string(repo.join("README.md")).unwrap();
    let block = readme
        .split("```text\n")
        .nth(1)
        .and_then(|b| b.split("```").next())
        .expect("README.md shows the main job's output in its first text block");
    assert!(
        block.trim_end() == printed.trim_end(),
        "README.md's main-job block differs from what `cargo run --release` prints:\n{printed}"
    );
}
