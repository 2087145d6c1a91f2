//! Memory footprint of the FMUs (harness = false, no timing):
//!
//! * the resident memory of this process (VmRSS of /proc/self/status) after 1e4 and after
//!   1e7 samples of the ANN-FSA controller FMU driven through the C API: the compressed
//!   fractional memory keeps it flat (a full-memory GL operator would hold 16 bytes a
//!   sample, 160 MB at 1e7);
//! * the serialized FMU state size (fmi2SerializedFMUstateSize, through
//!   `Slave::serialize_state`) of every model (the controller with each algorithm, the plant,
//!   the trajectory, and WaferStageTestbed, the loop in one FMU, when its archive is there)
//!   after 1e3 and after 1e6 samples (1 ms steps).
//!
//! `cargo bench --bench footprint` runs the full sizes. Without `--bench` in the arguments
//! (`cargo test --all-targets` runs bench targets as tests) it makes a tiny run (1e3/1e4
//! samples) that only checks that everything works.
//!
//! With `WAFER_BENCH_OUT=DIR` the figures are also written to DIR/footprint.json
//! (benches/run.sh).
//! Archives: `$WAFER_FMU_DIST` when it holds them, otherwise exported to a temporary folder.

use std::fmt::Write as _;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;
use wafer_fmu_tools::export::config::Config;
use wafer_fmu_tools::import::host::{Fmu, Slave};

const T: f64 = 1e-3;

fn archives() -> (PathBuf, Option<tempfile::TempDir>) {
    let names = ["ScanTrajectory.fmu", "WaferStageController.fmu", "WaferStagePlant.fmu"];
    if let Some(d) = std::env::var_os("WAFER_FMU_DIST").map(PathBuf::from) {
        if names.iter().all(|n| d.join(n).is_file()) {
            return (d, None);
        }
    }
    let tmp = tempfile::Builder::new().prefix("wafer-fmu-bench-").tempdir().unwrap();
    let lib = wafer_fmu_tools::export::find_library().unwrap();
    wafer_fmu_tools::export::export(&Config::default(), &lib, tmp.path()).unwrap();
    (tmp.path().to_path_buf(), Some(tmp))
}

/// VmRSS [kB] of this process.
fn vm_rss_kb() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .expect("VmRSS in /proc/self/status")
}

/// Inputs of sample k: a sinusoidal scan reference and a measured position a few um off.
fn controller_inputs(k: u64) -> [f64; 4] {
    use std::f64::consts::PI;
    let t = k as f64 * T;
    let w = 2.0 * PI * 0.2;
    let r = 0.02 * (w * t).sin();
    let e = 3e-6 * (2.0 * PI * 5.0 * t).sin();
    [r + e, r, 0.02 * w * (w * t).cos(), -0.02 * w * w * (w * t).sin()]
}

fn init(s: &mut Slave<'_>) {
    s.setup_experiment(0.0, None).unwrap();
    s.enter_initialization_mode().unwrap();
    s.exit_initialization_mode().unwrap();
}

/// One model instance driven one sample (1 ms step) at a time.
struct Driven<'a> {
    slave: Slave<'a>,
    inputs: Vec<u32>,
    kind: Kind,
    k: u64,
}

#[derive(Clone, Copy)]
enum Kind {
    Controller,
    Plant,
    /// No inputs: the trajectory, and the testbed (the whole loop in one FMU).
    Trajectory,
}

impl<'a> Driven<'a> {
    fn new(fmu: &'a Fmu, kind: Kind, algorithm: Option<i32>) -> Self {
        let mut slave = fmu.instantiate("footprint", false).unwrap();
        if let Some(a) = algorithm {
            let (_, vr) = fmu.variable("algorithm").unwrap();
            slave.set_integer(&[vr], &[a]).unwrap();
        }
        init(&mut slave);
        let inputs = match kind {
            Kind::Controller => {
                ["position_measured", "reference_position", "reference_velocity", "reference_acceleration"]
                    .iter()
                    .map(|n| fmu.real(n).unwrap())
                    .collect()
            }
            Kind::Plant => vec![fmu.real("current").unwrap()],
            Kind::Trajectory => vec![],
        };
        Driven { slave, inputs, kind, k: 0 }
    }

    /// Runs until `n` samples have been taken.
    fn run_to(&mut self, n: u64) {
        while self.k < n {
            let k = self.k;
            match self.kind {
                Kind::Controller => self.slave.set_real(&self.inputs, &controller_inputs(k)).unwrap(),
                Kind::Plant => {
                    let u = 0.5 * (2.0 * std::f64::consts::PI * 2.0 * k as f64 * T).sin();
                    self.slave.set_real(&self.inputs, &[u]).unwrap();
                }
                Kind::Trajectory => {}
            }
            self.slave.do_step(k as f64 * T, T).unwrap();
            self.k += 1;
        }
    }

    /// fmi2GetFMUstate + fmi2SerializedFMUstateSize (+ the serialization itself).
    fn state_size(&mut self) -> usize {
        let st = self.slave.get_state().unwrap();
        let bytes = self.slave.serialize_state(&st).unwrap();
        self.slave.free_state(st).unwrap();
        bytes.len()
    }
}

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    let (rss_small, rss_large) = if full { (10_000u64, 10_000_000u64) } else { (1_000, 10_000) };
    let (state_small, state_large) = if full { (1_000u64, 1_000_000u64) } else { (10, 1_000) };
    if !full {
        println!("footprint: test mode (tiny run; `cargo bench --bench footprint` for the real sizes)");
    }
    let (dir, _tmp) = archives();
    let controller = Fmu::open(&dir.join("WaferStageController.fmu")).unwrap();
    let plant = Fmu::open(&dir.join("WaferStagePlant.fmu")).unwrap();
    let trajectory = Fmu::open(&dir.join("ScanTrajectory.fmu")).unwrap();
    let testbed_path = dir.join("WaferStageTestbed.fmu");
    let testbed = testbed_path.is_file().then(|| Fmu::open(&testbed_path).unwrap());
    let mut json = String::from("{\n");

    // Resident memory first, before anything else allocates in this process.
    let mut ann = Driven::new(&controller, Kind::Controller, Some(4));
    ann.run_to(rss_small);
    let rss_a = vm_rss_kb();
    let t0 = Instant::now();
    ann.run_to(rss_large);
    let elapsed = t0.elapsed();
    let rss_b = vm_rss_kb();
    black_box(ann.state_size());
    drop(ann);
    println!(
        "ANN_FSA through the C API: VmRSS {rss_a} kB after {rss_small} samples, {rss_b} kB after {rss_large} \
         (ratio {:.3}; {:.0} ns per sample)",
        rss_b as f64 / rss_a as f64,
        elapsed.as_nanos() as f64 / (rss_large - rss_small) as f64
    );
    writeln!(
        json,
        "  \"rss\": {{\"small_samples\": {rss_small}, \"small_kb\": {rss_a}, \
         \"large_samples\": {rss_large}, \"large_kb\": {rss_b}}},"
    )
    .unwrap();

    // Serialized state sizes.
    let mut rows = Vec::new();
    let mut models = vec![
        ("WaferStageController PID", &controller, Kind::Controller, Some(1)),
        ("WaferStageController SMC", &controller, Kind::Controller, Some(2)),
        ("WaferStageController FOSTA", &controller, Kind::Controller, Some(3)),
        ("WaferStageController ANN_FSA", &controller, Kind::Controller, Some(4)),
        ("WaferStagePlant", &plant, Kind::Plant, None),
        ("ScanTrajectory", &trajectory, Kind::Trajectory, None),
    ];
    if let Some(t) = &testbed {
        models.push(("WaferStageTestbed", t, Kind::Trajectory, None));
    }
    for (name, fmu, kind, alg) in models {
        let mut d = Driven::new(fmu, kind, alg);
        d.run_to(state_small);
        let a = d.state_size();
        d.run_to(state_large);
        let b = d.state_size();
        println!(
            "{name}: serialized FMU state {a} bytes after {state_small} samples, \
             {b} bytes after {state_large}"
        );
        rows.push(format!("    {{\"model\": \"{name}\", \"small\": {a}, \"large\": {b}}}"));
    }
    writeln!(
        json,
        "  \"state_size\": {{\"small_samples\": {state_small}, \"large_samples\": {state_large}, \
         \"models\": [\n{}\n  ]}}\n}}",
        rows.join(",\n")
    )
    .unwrap();
    if let (true, Some(dir)) = (full, std::env::var_os("WAFER_BENCH_OUT")) {
        std::fs::write(std::path::Path::new(&dir).join("footprint.json"), json).unwrap();
    }
}
