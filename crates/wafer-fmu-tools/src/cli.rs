//! The `wafer-fmu` command: exports the FMUs and runs the paper's experiment through them.
//! The binary (`src/main.rs`) and the Python package's `wafer-fmu` console script (through
//! the extension `wafer_fmu._native.cli`) both run [`main`], so the installed command has
//! every subcommand and option of the Rust one, with the same output.
//!
//! * no arguments (or `run`): the main job: export to `dist/`, run Case 1 and Case 2 for
//!   the four controllers over 10 noise seeds through the archives, with the paper's gains
//!   and with the tuned presets of `presets/tuned/`, print Table 1 and write `results/`;
//! * `export [--config FILE.toml] [--out DIR] [--library PATH]
//!   [--platforms linux64,win64,aarch64-linux] [--win64-library PATH] [--aarch64-library PATH]
//!   [--fmi-version 2|3|2,3] [--ssp]`: write the archives (and the SSP package);
//! * `simulate`: one closed loop through the archives of a folder (FMI 2.0 or FMI 3.0
//!   Co-Simulation, each loaded as its description says), its trace as CSV;
//! * `tune --controller NAME [--out preset.toml]`: optimise a controller's gains.

use crate::experiment::{self, plots, tune, ExperimentSpec, Row, CONTROLLERS, PAPER_TABLE1};
use crate::export::{
    binary_folders, config::Config, export, export_with, find_library, trajectory_of, ExportOptions, Platform,
};
use crate::master::request::{settings, PlantRequest};
use crate::master::solver::Tolerances;
use crate::master::{simulate, ControllerInterface, LoopFmus, LoopSetup, PlantMap};
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::collections::BTreeMap;
use std::ffi::OsString;
use std::io::Write;
use std::path::{Path, PathBuf};
use wafer_fmu::description::{FmiVersion, Start};

/// A number of the command line read as `f64` and shown as written, so that `--help` prints
/// a default `1e-11`, not `0.00000000001` ([`wafer_core::shown::Shown`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Written(f64);

impl std::str::FromStr for Written {
    type Err = std::num::ParseFloatError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        s.trim().parse().map(Written)
    }
}

impl std::fmt::Display for Written {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", wafer_core::shown::Shown(self.0))
    }
}

#[derive(Parser)]
#[command(
    name = "wafer-fmu",
    version,
    about = "FMI 2.0 and 3.0 wafer-stage FMUs: export, experiment, tuning"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// The most an FMU archive that is opened may unpack to, in all and per entry: TOTAL or
    /// TOTAL,ENTRY in bytes or with a suffix K, M or G (default 1G,256M, or
    /// WAFER_FMU_MAX_UNPACKED); an archive beyond it is refused before anything is unpacked.
    #[arg(long, global = true, value_name = "TOTAL[,ENTRY]")]
    max_unpacked: Option<String>,
}

/// A plant of the user's in place of WaferStagePlant.
#[derive(Args, Clone, Default)]
struct PlantArgs {
    /// Your own plant: an FMU of FMI 2.0 or 3.0, Co-Simulation or Model Exchange, with a
    /// binary for this platform, used in place of WaferStagePlant.
    #[arg(long)]
    plant: Option<PathBuf>,
    /// The interface of --plant to run: cs (Co-Simulation: the FMU steps itself) or me
    /// (Model Exchange: the master integrates it with DOPRI5, DOP853 where that costs less,
    /// or Radau IIA once it proves stiff, and handles its events).
    /// Default: cs when the archive has a Co-Simulation interface, else me; the one taken
    /// is printed to stderr.
    #[arg(long, value_name = "cs|me")]
    plant_interface: Option<String>,
    /// Model Exchange plants: the integrator's relative tolerance (0 < RTOL < 1).
    #[arg(long, value_name = "RTOL", default_value_t = Written(Tolerances::DEFAULT.rtol))]
    plant_rtol: Written,
    /// Model Exchange plants: the integrator's absolute tolerance (> 0), times each state's
    /// nominal value.
    #[arg(long, value_name = "ATOL", default_value_t = Written(Tolerances::DEFAULT.atol))]
    plant_atol: Written,
    /// Binds a role of the loop to a variable of --plant: current (the plant's input
    /// receives current x FACTOR, e.g. current=F*33.2554 for a force input),
    /// position_measured (the controller receives the output x FACTOR [m], e.g.
    /// position_measured=x_mm*0.001), position (the true position x FACTOR [m], whose
    /// error beside the measured one is the true error; default: the measured one). FACTOR
    /// defaults to 1.
    #[arg(long = "map", value_name = "ROLE=NAME[*FACTOR]")]
    map: Vec<String>,
    /// A parameter or start value of --plant.
    #[arg(long = "plant-set", value_name = "NAME=VALUE")]
    plant_set: Vec<String>,
}

impl PlantArgs {
    /// The request these options make.
    fn request(&self) -> PlantRequest {
        PlantRequest {
            plant: self.plant.clone(),
            interface: self.plant_interface.clone(),
            rtol: self.plant_rtol.0,
            atol: self.plant_atol.0,
            map: self.map.clone(),
            plant_set: self.plant_set.clone(),
        }
    }

    /// The loop's archives from `dir` with this plant (checked before anything runs), and
    /// the plant's start values; says on stderr which interface of a --plant it took.
    fn open(&self, dir: &Path) -> Result<(LoopFmus, BTreeMap<String, Start>), String> {
        let (loaded, values) = self.request().open(dir)?;
        if let Some(plant) = &self.plant {
            eprintln!(
                "plant: {}, {}",
                plant.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default(),
                loaded.plant_summary().split_once(", ").map(|(_, k)| k.to_string()).unwrap_or_default()
            );
        }
        Ok((loaded, values))
    }
}

#[derive(Subcommand)]
enum Command {
    /// The PID loop in the frequency domain: margins, crossover, sensitivity peak and
    /// bandwidth of the sampled loop on the nominal model; Bode and Nyquist plots, tables
    /// (Markdown, CSV), the transfer functions (TOML) and an HTML report.
    Analyze {
        /// Start-value overrides ([controller] pid_crossover_frequency, A_nominal, ...).
        #[arg(long)]
        config: Option<PathBuf>,
        /// A start value of the controller: controller.NAME=VALUE (instead of --config).
        #[arg(long = "set", value_name = "controller.NAME=VALUE")]
        set: Vec<String>,
        /// Output folder.
        #[arg(long, default_value = "results/analysis")]
        out: PathBuf,
        /// Your plant as a linear state-space model: a TOML file with a = [[...], ...]
        /// (n x n), b = [...], c = [...] (n each), d = number (default 0), from current [A]
        /// to position [m].
        #[arg(long, value_name = "FILE.toml", conflicts_with = "plant")]
        linear_model: Option<PathBuf>,
        /// Where --plant is measured: standstill (the stage held at position 0), or
        /// velocity=V, a constant velocity V [m/s], |V| <= 1. Default: standstill.
        #[arg(long, value_name = "standstill|velocity=V")]
        operating_point: Option<String>,
        /// Where --plant's response comes from: linearised (A, B, C, D at the operating
        /// point by the FMU's directional derivatives, or central differences without them;
        /// needs a Model Exchange interface) or measured (a multisine through the FMU).
        /// Default: linearised when the archive has a Model Exchange interface that is run
        /// (--plant-interface me, or an FMU of that interface only) or that declares
        /// directional derivatives; else measured.
        #[arg(long, value_name = "measured|linearised")]
        response: Option<String>,
        /// With --plant (your FMU, or this project's WaferStagePlant.fmu): the loops on that
        /// plant, its frequency response linearised or measured through the FMU in the master.
        #[command(flatten)]
        plant: PlantArgs,
    },
    /// Write one archive per model (ScanTrajectory.fmu, WaferStagePlant.fmu,
    /// WaferStageController.fmu, ...), each with documentation/index.html.
    Export {
        /// Start-value overrides per model ([trajectory], [plant], [controller]).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Output folder.
        #[arg(long, default_value = "dist")]
        out: PathBuf,
        /// The crate's linux64 shared library (default: beside this executable).
        #[arg(long)]
        library: Option<PathBuf>,
        /// Platforms to put binaries for, comma-separated: linux64, win64, aarch64-linux. win64
        /// needs the library cross-compiled with `cargo build --release -p wafer-fmu --lib --target
        /// x86_64-pc-windows-gnu`, aarch64-linux the one built with `--target
        /// aarch64-unknown-linux-gnu`; FMI 2.0 names no aarch64 platform, so aarch64-linux goes
        /// into FMI 3.0 archives only (--fmi-version 3 or 2,3).
        #[arg(long, default_value = "linux64")]
        platforms: String,
        /// The win64 DLL (default: target/x86_64-pc-windows-gnu/release/wafer_fmu.dll).
        #[arg(long)]
        win64_library: Option<PathBuf>,
        /// The aarch64-linux shared library (default:
        /// target/aarch64-unknown-linux-gnu/release/libwafer_fmu.so).
        #[arg(long)]
        aarch64_library: Option<PathBuf>,
        /// FMI versions to export: 2, 3, or 2,3 (both, into the sub-folders fmi2/ and fmi3/
        /// of --out). FMI 3.0 archives put the binaries under x86_64-linux, x86_64-windows and
        /// aarch64-linux.
        #[arg(long, default_value = "2")]
        fmi_version: String,
        /// FMI 3.0: describe the controller without its clock sample (no Event Mode, no
        /// Scheduled Execution, the inputs continuous), for an importer that enters Event
        /// Mode but drives no clocks (fmucontainer 2.0 exchanges no clocked variable then).
        #[arg(long)]
        no_clocks: bool,
        /// Also write WaferStageLoop.ssp: the closed loop of the three FMUs as an SSP 1.0 package
        /// (with --plant and --map: with your plant in place of WaferStagePlant).
        #[arg(long)]
        ssp: bool,
        /// Folder of tuned presets: the SSP package gets variants with the tuned gains of
        /// the exported algorithm when its preset is there.
        #[arg(long, default_value = "presets/tuned")]
        presets: PathBuf,
        #[command(flatten)]
        plant: PlantArgs,
    },
    /// The main job: export, run the experiment through the archives, write results/.
    Run {
        /// Start-value overrides for the exported archives.
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, default_value = "dist")]
        out: PathBuf,
        /// Folder for table1.csv, table1.md and the figures.
        #[arg(long, default_value = "results")]
        results: PathBuf,
        /// Number of noise seeds (1, 2, ... n).
        #[arg(long, default_value_t = 10)]
        seeds: i32,
        /// Folder of tuned presets (<controller>.toml); missing files are skipped.
        #[arg(long, default_value = "presets/tuned")]
        presets: PathBuf,
    },
    /// Run one closed loop through exported archives and write its trace as CSV. Prints
    /// rms_error_m and peak_error_m (the error as the sensor reads it: measured position -
    /// reference, as Table 1), rms_true_error_m and peak_true_error_m (the stage's true
    /// error: the true position, --map position=..., - reference) and rms_current_a.
    Simulate {
        /// Folder with the three archives, each FMI 2.0 or FMI 3.0 Co-Simulation (e.g. the
        /// output of export --fmi-version 3).
        #[arg(long, default_value = "dist")]
        fmus: PathBuf,
        /// Parameter or start value: MODEL.NAME=VALUE with MODEL one of trajectory,
        /// plant, controller (e.g. controller.algorithm=PID, plant.noise_seed=3).
        #[arg(long = "set", value_name = "MODEL.NAME=VALUE")]
        set: Vec<String>,
        /// Communication step [s].
        #[arg(long, default_value_t = 1e-3)]
        step: f64,
        /// Stop time [s] (default: the trajectory's duration).
        #[arg(long)]
        stop: Option<f64>,
        /// Output CSV (time, reference, measured, position, error, true_error, current), full
        /// precision, in SI units after the plant's mapping.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// How the controller is driven: cs (Co-Simulation, it samples inside doStep),
        /// cs-events (FMI 3.0 Co-Simulation with Event Mode: the master activates its clock
        /// at every tick) or se (FMI 3.0 Scheduled Execution: a model partition per tick).
        /// The clocked two need the FMI 3.0 controller; with --step equal to its sample
        /// period all three give the same trace bit for bit.
        #[arg(long, default_value = "cs", value_name = "cs|cs-events|se")]
        controller_interface: String,
        #[command(flatten)]
        plant: PlantArgs,
    },
    /// Optimise a controller's gains against the plant FMU (Nelder-Mead) and write a preset.
    Tune {
        /// PID, SMC, FOSTA or ANN-FSA.
        #[arg(long)]
        controller: String,
        /// Where to write the preset (a configuration file the exporter accepts).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Folder with the three archives (exported first when missing).
        #[arg(long, default_value = "dist")]
        fmus: PathBuf,
        /// Nelder-Mead iterations.
        #[arg(long, default_value_t = 60)]
        iterations: u64,
        /// Start gains NAME=VALUE (default: the paper's).
        #[arg(long = "start", value_name = "NAME=VALUE")]
        start: Vec<String>,
        /// Start from the gains of a preset file (its [controller] entries that this
        /// controller tunes); --start entries override them.
        #[arg(long)]
        start_from: Option<PathBuf>,
        /// PID with --plant: the smallest phase margin [deg] allowed on that plant (its
        /// measured response); without --plant, on the design model.
        #[arg(long, value_name = "DEG", default_value_t = tune::PID_MIN_PHASE_MARGIN)]
        min_phase_margin: f64,
        /// PID with --plant: the largest sensitivity peak Ms = max |1/(1 + L)| allowed on
        /// that plant.
        #[arg(long, value_name = "MS", default_value_t = tune::PID_MAX_SENSITIVITY)]
        max_sensitivity: f64,
        /// PID with --plant: where that plant's response for the floors comes from, at
        /// standstill (as analyze --response; the same default).
        #[arg(long, value_name = "measured|linearised")]
        response: Option<String>,
        /// The error whose worst-case RMS is minimised: measured (measured position -
        /// reference, as Table 1) or true (the true position - reference: --map position=...).
        #[arg(long, value_name = "measured|true", default_value = "measured")]
        objective: String,
        /// With --plant, the cost is the RMS error with that plant (no robustness set).
        #[command(flatten)]
        plant: PlantArgs,
    },
}

fn load_config(path: Option<&PathBuf>) -> Result<Config, String> {
    match path {
        None => Config::compiled(),
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| format!("cannot read {}: {e}", p.display()))?;
            Config::parse(&text, &p.display().to_string())
        }
    }
}

fn do_export(
    config: Option<&PathBuf>,
    out: &Path,
    library: Option<&PathBuf>,
    quiet: bool,
) -> Result<Config, String> {
    let cfg = load_config(config)?;
    for w in &cfg.warnings {
        eprintln!("warning: {w}");
    }
    let lib = match library {
        Some(l) => l.clone(),
        None => default_library()?,
    };
    for p in export(&cfg, &lib, out)? {
        if !quiet {
            println!("wrote {}", p.display());
        }
    }
    Ok(cfg)
}

/// The `export` subcommand.
fn export_cmd(
    config: Option<&PathBuf>,
    out: &Path,
    library: Option<&PathBuf>,
    platforms: &str,
    win64_library: Option<&PathBuf>,
    aarch64_library: Option<&PathBuf>,
    (fmi_version, no_clocks): (&str, bool),
    ssp: bool,
    presets: &Path,
    plant: &PlantArgs,
) -> Result<(), String> {
    let platforms = Platform::parse_list(platforms)?;
    let versions = FmiVersion::parse_list(fmi_version)?;
    // The platforms the versions can carry, before any library is looked for.
    binary_folders(&platforms, &versions)?;
    let cfg = load_config(config)?;
    if let Some(first) = plant.plant_set.first() {
        return Err(format!(
            "--plant-set {first}: export does not set the plant's parameters; export your plant with them"
        ));
    }
    if let Some(i) = &plant.plant_interface {
        return Err(format!(
            "--plant-interface {i}: export --ssp takes FMI 2.0 Co-Simulation plants only; \
             simulate --plant runs the other kinds"
        ));
    }
    let ssp_plant = match &plant.plant {
        Some(p) => Some((p.clone(), PlantMap::parse(&plant.map)?)),
        None => {
            if let Some(first) = plant.map.first() {
                return Err(format!("--map {first}: --map needs --plant FILE.fmu"));
            }
            None
        }
    };
    let mut libraries = Vec::new();
    for p in platforms {
        let path = match p {
            Platform::Linux64 => match library {
                Some(l) => l.clone(),
                None => default_library()?,
            },
            Platform::Win64 => match win64_library {
                Some(l) => l.clone(),
                None => p.find_cross_library()?,
            },
            Platform::Aarch64Linux => match aarch64_library {
                Some(l) => l.clone(),
                None => p.find_cross_library()?,
            },
        };
        libraries.push((p, path));
    }
    for w in &cfg.warnings {
        eprintln!("warning: {w}");
    }
    let opts = ExportOptions {
        libraries,
        ssp,
        ssp_plant,
        presets: Some(presets.to_path_buf()),
        versions,
        no_clocks,
    };
    let (paths, warnings) = export_with(&cfg, &opts, out)?;
    for w in warnings {
        eprintln!("warning: {w}");
    }
    for p in paths {
        println!("wrote {}", p.display());
    }
    Ok(())
}

fn bar(total: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(total);
    if let Ok(style) = ProgressStyle::with_template("{msg:<28} [{bar:40}] {pos}/{len} {elapsed}") {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(what.to_string());
    pb
}

fn base_setup(cfg: &Config) -> LoopSetup {
    LoopSetup {
        trajectory: cfg.of("ScanTrajectory"),
        controller: cfg.of("WaferStageController"),
        plant: cfg.of("WaferStagePlant"),
        ..Default::default()
    }
}

/// Reads the [controller] section of each preset file present.
fn load_presets(dir: &Path) -> Result<BTreeMap<String, BTreeMap<String, Start>>, String> {
    let mut out = BTreeMap::new();
    for (name, _) in CONTROLLERS {
        let path = dir.join(format!("{name}.toml"));
        if !path.is_file() {
            continue;
        }
        let text =
            std::fs::read_to_string(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let cfg = Config::parse(&text, &path.display().to_string())?;
        let mut gains = cfg.of("WaferStageController");
        gains.remove("algorithm");
        out.insert(name.to_string(), gains);
    }
    Ok(out)
}

fn um(x: f64) -> String {
    format!("{:.3}", x * 1e6)
}

/// Table 1 beside the paper's numbers, plus the metrics beyond RMS.
fn print_table(title: &str, rows: &[Row]) -> String {
    let mut s = format!("\n{title}\n\n");
    s.push_str("| controller | case | RMS mean [um] | RMS std [um] | paper RMS [um] | C2 - C1 [um] | paper C2 - C1 [um] | peak [um] | MA [um] | MSD [um] | peak in transition [%] | settling [ms] | I rms [A] | I peak [A] | chattering [A] | saturation [%] |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        let paper = PAPER_TABLE1.iter().find(|p| p.0 == r.controller);
        let paper_rms = paper.map(|p| if r.case == 1 { p.1 } else { p.2 });
        let other = rows.iter().find(|o| o.controller == r.controller && o.case != r.case);
        let (diff, paper_diff) = if r.case == 2 {
            (
                other.map(|o| format!("{:+.3}", (r.rms_mean - o.rms_mean) * 1e6)).unwrap_or_default(),
                paper.map(|p| format!("{:+.2}", p.2 - p.1)).unwrap_or_default(),
            )
        } else {
            (String::new(), String::new())
        };
        let m = &r.mean;
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.0} | {} | {:.4} | {:.3} | {:.1} | {:.2} |\n",
            r.controller,
            r.case,
            um(r.rms_mean),
            um(r.rms_std),
            paper_rms.map(|x| format!("{x:.2}")).unwrap_or_default(),
            diff,
            paper_diff,
            um(m.peak_error),
            um(m.ma),
            um(m.msd),
            r.peak_in_transition * 100.0,
            if m.settling_time.is_finite() { format!("{:.1}", m.settling_time * 1e3) } else { "never".into() },
            m.rms_current,
            m.peak_current,
            m.chattering,
            m.saturation_duty * 100.0
        ));
    }
    s.push('\n');
    for (claim, held, why) in experiment::claims(rows) {
        s.push_str(&format!(
            "- claim {claim}: **{}** ({why})\n",
            if held { "holds" } else { "does not hold" }
        ));
    }
    s
}

fn run(
    config: Option<&PathBuf>,
    out: &Path,
    results: &Path,
    seeds: i32,
    presets: &Path,
) -> Result<(), String> {
    if seeds < 1 {
        return Err(format!("--seeds {seeds}: expected at least 1"));
    }
    let cfg = do_export(config, out, None, false)?;
    let traj = trajectory_of(&cfg)?;
    let fmus = LoopFmus::open(out)?;
    std::fs::create_dir_all(results).map_err(|e| format!("cannot create {}: {e}", results.display()))?;
    let tuned = load_presets(presets)?;
    let mut md = String::from("# Table 1, reproduced through the exported FMUs\n");
    md.push_str(&format!(
        "\nCase 1: no extra disturbance; Case 2: a_d = 0.03 m/s^2 at 1 Hz. {seeds} noise seeds per controller and case; \
         RMS over the whole {:.3} s scan, sampled at 1 kHz; MA/MSD over the 250-sample exposure window during constant velocity; \
         peak in transition: share of seeds whose peak error lies in an acceleration phase or <= 50 ms after one; \
         settling to +-1 um after each acceleration phase (the largest; never: some phase does not settle into the band).\n",
        traj.duration()
    ));
    let mut csv = String::new();
    let mut both_errors = vec![];
    let sets: Vec<(&str, BTreeMap<String, BTreeMap<String, Start>>)> = if tuned.is_empty() {
        vec![("paper", BTreeMap::new())]
    } else {
        vec![("paper", BTreeMap::new()), ("tuned", tuned)]
    };
    for (label, gains) in &sets {
        let spec = ExperimentSpec {
            seeds: (1..=seeds).collect(),
            base: base_setup(&cfg),
            gains: gains.clone(),
            threads: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(2).min(8),
        };
        let pb = bar(0, &format!("experiment, {label} gains"));
        let pb2 = pb.clone();
        let results_v = experiment::run(&fmus, &traj, &spec, &move |done, total| {
            pb2.set_length(total as u64);
            pb2.set_position(done as u64);
        })?;
        pb.finish_and_clear();
        let rows = experiment::table(&results_v);
        let title = format!(
            "Table 1 with the {label} gains (simulation, mean over {seeds} seeds; paper: real testbed)"
        );
        let text = print_table(&title, &rows);
        println!("{text}");
        md.push_str(&format!("\n## {label} gains\n{text}"));
        let table = experiment::table_csv(&rows);
        both_errors.push((*label, rows.clone()));
        if csv.is_empty() {
            csv = table.clone();
            // The figures show the paper's gains.
            let traces: Vec<(&str, u8, &crate::master::Trace)> = results_v
                .iter()
                .filter_map(|r| r.trace.as_ref().map(|t| (r.controller, r.case, t)))
                .collect();
            if let Some((_, _, t)) = traces.first() {
                let acc: Vec<f64> = t.time.iter().map(|&x| traj.eval(x).acceleration).collect();
                plots::reference(&results.join("reference.png"), t, &acc)?;
            }
            for case in [1u8, 2] {
                let of_case: Vec<(&str, &crate::master::Trace)> =
                    traces.iter().filter(|(_, c, _)| *c == case).map(|(n, _, t)| (*n, *t)).collect();
                plots::errors(&results.join(format!("errors_case{case}.png")), case, &of_case)?;
            }
            plots::table_bars(&results.join("table1.png"), &rows)?;
        } else {
            std::fs::write(results.join(format!("table1_{label}.csv")), &table)
                .map_err(|e| format!("cannot write results: {e}"))?;
        }
    }
    std::fs::write(results.join("table1.csv"), csv).map_err(|e| format!("cannot write results: {e}"))?;
    std::fs::write(results.join("table1.md"), md).map_err(|e| format!("cannot write results: {e}"))?;
    std::fs::write(results.join("table1_true_error.csv"), experiment::true_error_csv(&both_errors))
        .map_err(|e| format!("cannot write results: {e}"))?;
    println!(
        "wrote {}/table1.csv, table1.md, table1_true_error.csv, reference.png, errors_case1.png, errors_case2.png, table1.png",
        results.display()
    );
    Ok(())
}

fn simulate_cmd(
    fmus: &Path,
    set: &[String],
    (step, stop): (f64, Option<f64>),
    csv: Option<&PathBuf>,
    controller_interface: &str,
    plant: &PlantArgs,
) -> Result<(), String> {
    let controller_interface = ControllerInterface::parse(controller_interface)?;
    let cfg = settings(set)?;
    plant.request().check_settings(set)?;
    let (loaded, plant_values) = plant.open(fmus)?;
    let mut setup = LoopSetup { step, stop, controller_interface, ..base_setup(&cfg) };
    setup.plant.extend(plant_values);
    let trace = simulate(&loaded, &setup).map_err(|e| e.to_string())?;
    println!("{}", trace.summary().line());
    if let Some(path) = csv {
        std::fs::write(path, trace.to_csv()).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    Ok(())
}

fn tune_cmd(
    controller: &str,
    out: Option<&PathBuf>,
    fmus: &Path,
    iterations: u64,
    start: &[String],
    start_from: Option<&PathBuf>,
    floors: tune::Floors,
    response: Option<&str>,
    objective: &str,
    plant: &PlantArgs,
) -> Result<(), String> {
    let objective = tune::Objective::parse(objective)?;
    if response.is_some() && (controller != "PID" || plant.plant.is_none()) {
        return Err(
            "--response goes with --controller PID and --plant FILE.fmu (the source of the margin floors)"
                .into(),
        );
    }
    let tuned = tune::tuned_gains(controller)?;
    floors.check()?;
    if !fmus.join("WaferStageController.fmu").is_file() {
        do_export(None, fmus, None, true)?;
    }
    let mut start_gains = BTreeMap::new();
    if let Some(file) = start_from {
        for (k, v) in load_config(Some(file))?.of("WaferStageController") {
            if let (Some(_), Start::Real(x)) = (tuned.iter().find(|(n, _, _)| *n == k), v) {
                start_gains.insert(k, x);
            }
        }
    }
    for s in start {
        let (k, v) = s.split_once('=').ok_or_else(|| format!("--start {s}: expected NAME=VALUE"))?;
        let v: f64 = v.parse().map_err(|_| format!("--start {s}: {v} is not a number"))?;
        if !tune::tuned_gains(controller)?.iter().any(|(n, _, _)| *n == k) {
            return Err(format!("--start {s}: {k} is not a tuned gain of {controller}"));
        }
        start_gains.insert(k.to_string(), v);
    }
    let (loaded, plant_values) = plant.open(fmus)?;
    if objective == tune::Objective::True && loaded.plant_map.position.is_none() {
        return Err(format!(
            "--objective true: the plant {} has no true position mapped; give it with --map position=NAME*FACTOR \
             (or tune the measured error, --objective measured)",
            loaded.plant.description().model_name
        ));
    }
    let mut base = LoopSetup::default();
    base.plant.extend(plant_values);
    let traj = trajectory_of(&Config::default())?;
    let pb = ProgressBar::new_spinner();
    pb.set_message(format!("tuning {controller}"));
    let pb2 = pb.clone();
    let progress = Box::new(move |n: usize, best: f64| {
        pb2.set_message(format!("evaluation {n}: best worst-case RMS {:.4} um", best * 1e6));
        pb2.tick();
    });
    // PID on a plant of the user's: its margins are kept on that plant's response.
    let pid = crate::analyze::pid_params_of(&BTreeMap::new())?;
    let plant_response = if controller == "PID" && plant.plant.is_some() {
        let op = crate::analyze::measure::OperatingPoint::default();
        Some(plant_response_of(plant, &pid, op, response, "for the margin floors")?)
    } else {
        None
    };
    let mut t = tune::tune_with(
        &loaded,
        &traj,
        controller,
        &start_gains,
        base,
        iterations,
        floors,
        objective,
        plant_response.clone(),
        progress,
    )?;
    if let Some(file) = start_from {
        t.start = format!("the gains of {} ({})", file.display(), t.start);
    }
    pb.finish_and_clear();
    println!(
        "{controller}: worst-case RMS of the {} over {} {:.4} um -> {:.4} um ({} evaluations)",
        objective.words(),
        t.plants.replace("\n# ", " "),
        t.start_cost * 1e6,
        t.cost * 1e6,
        t.evaluations
    );
    for (k, v) in &t.gains {
        println!("  {k} = {v}");
    }
    if let Some(plant) = &plant_response {
        let fc0 = start_gains.get("pid_crossover_frequency").copied().unwrap_or(pid.crossover_frequency);
        let p0 = wafer_core::control::pid::PidParams { crossover_frequency: fc0, ..pid };
        println!("  start pid_crossover_frequency = {fc0}: margins {}", tune::margins_words(&p0, plant));
        let fc = match t.gains.get("pid_crossover_frequency") {
            Some(Start::Real(x)) => *x,
            _ => pid.crossover_frequency,
        };
        let p = wafer_core::control::pid::PidParams { crossover_frequency: fc, ..pid };
        println!(
            "  margins {} (floors: PM >= {} deg, Ms <= {})",
            tune::margins_words(&p, plant),
            floors.min_phase_margin,
            floors.max_sensitivity
        );
    }
    let text = tune::preset_toml(&t);
    Config::parse(&text, "tuned preset")?;
    if let Some(path) = out {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        }
        std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// The response of `--plant` at `op` from the source `response` asks for (default:
/// [`ResponseSource::default_for`] the interface run); says on stderr which (`why`: what
/// it is for).
///
/// [`ResponseSource::default_for`]: crate::analyze::plant::ResponseSource::default_for
fn plant_response_of(
    plant: &PlantArgs,
    params: &wafer_core::control::pid::PidParams,
    op: crate::analyze::measure::OperatingPoint,
    response: Option<&str>,
    why: &str,
) -> Result<crate::analyze::plant::PlantResponse, String> {
    use crate::analyze::plant::{self, ResponseSource};
    let (fmu, map, options, values) = plant.request().open_plant()?;
    let path = plant.plant.as_ref().ok_or("--plant FILE.fmu is needed")?;
    let d = fmu.description();
    let source = match response {
        Some(r) => ResponseSource::parse(r)?,
        None => ResponseSource::default_for(d, fmu.interface()),
    };
    let name = &d.model_name;
    let pb = ProgressBar::new_spinner();
    pb.enable_steady_tick(std::time::Duration::from_millis(200));
    let r = match source {
        ResponseSource::Measured => {
            pb.set_message(format!("measuring {name} ({}) {why}", op.describe()));
            plant::measure_plant(&fmu, &map, &values, &options, params, op)
        }
        ResponseSource::Linearised => {
            if let Some(e) = plant::not_linearisable(d) {
                return Err(format!("--response linearised: {e}"));
            }
            pb.set_message(format!("linearising {name} ({}) {why}", op.describe()));
            plant::linearise_plant(path, &map, &values, params, op)
        }
    };
    pb.finish_and_clear();
    r
}

fn analyze_cmd(
    config: Option<&PathBuf>,
    set: &[String],
    out: &Path,
    linear_model: Option<&PathBuf>,
    operating_point: Option<&str>,
    response: Option<&str>,
    plant: &PlantArgs,
) -> Result<(), String> {
    use crate::analyze::{linear::StateSpace, measure::OperatingPoint, plant, plant_report::PlantAnalysis};
    if config.is_some() && !set.is_empty() {
        return Err("analyze takes --config or --set, not both".into());
    }
    let cfg = if set.is_empty() { load_config(config)? } else { settings(set)? };
    if let Some(s) = set.iter().find(|s| !s.starts_with("controller.")) {
        return Err(format!(
            "--set {s}: analyze takes controller.NAME=VALUE; the plant's values go through --plant-set"
        ));
    }
    let gains = cfg.of("WaferStageController");
    let params = crate::analyze::pid_params_of(&gains)?;
    let written = if plant.plant.is_none() && linear_model.is_none() {
        if let Some(op) = operating_point {
            return Err(format!("--operating-point {op}: needs --plant FILE.fmu"));
        }
        if let Some(first) = plant.map.first().or(plant.plant_set.first()) {
            return Err(format!("{first}: --map and --plant-set need --plant FILE.fmu"));
        }
        if let Some(i) = &plant.plant_interface {
            return Err(format!("--plant-interface {i}: needs --plant FILE.fmu"));
        }
        if let Some(r) = response {
            return Err(format!("--response {r}: needs --plant FILE.fmu"));
        }
        let analysis = crate::analyze::report::Analysis::of_pid(params);
        let written = analysis.write(out)?;
        print!("{}", analysis.markdown());
        written
    } else {
        let smc = crate::analyze::smc_params_of(&gains)?;
        let nominal = StateSpace::nominal(params.common.a_nominal, params.common.b_nominal);
        let response = match linear_model {
            Some(file) => {
                if let Some(op) = operating_point {
                    return Err(format!(
                        "--operating-point {op}: a linear model has no operating point; it goes with --plant"
                    ));
                }
                if let Some(first) = plant.map.first().or(plant.plant_set.first()) {
                    return Err(format!(
                        "{first}: --map and --plant-set go with --plant FILE.fmu, not --linear-model"
                    ));
                }
                if let Some(r) = response {
                    return Err(format!("--response {r}: goes with --plant FILE.fmu, not --linear-model"));
                }
                let text = std::fs::read_to_string(file)
                    .map_err(|e| format!("cannot read {}: {e}", file.display()))?;
                let what = format!("--linear-model {}", file.display());
                let model = StateSpace::from_toml(&text, &what)?;
                let name = file.file_stem().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                plant::PlantResponse::linear(
                    name,
                    model,
                    format!("the state-space model of {}", file.display()),
                    params.common.sample_period,
                    nominal,
                )
            }
            None => {
                let op = operating_point.map(OperatingPoint::parse).transpose()?.unwrap_or_default();
                plant_response_of(plant, &params, op, response, "")?
            }
        };
        let analysis = PlantAnalysis::new(params, smc, response);
        let written = analysis.write(out)?;
        print!("{}", analysis.markdown());
        written
    };
    let names: Vec<String> =
        written.iter().filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned())).collect();
    println!("\nwrote {}/{}", out.display(), names.join(", "));
    Ok(())
}

/// The FMU library that `export` and the main job put into the archives when no
/// `--library` is given, when set by [`main`]; else the one beside the running executable
/// ([`find_library`]).
static DEFAULT_LIBRARY: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();

fn default_library() -> Result<PathBuf, String> {
    match DEFAULT_LIBRARY.get() {
        Some(p) => Ok(p.clone()),
        None => find_library(),
    }
}

/// Runs the command line `args` (the program name first) and returns the exit status: 0,
/// 1 when a subcommand failed (its message on stderr, `error: ...`), 2 for a usage error
/// (clap's message). `library`: the FMU library to export when `--library` is not given
/// (the Python extension passes the one it embeds; the binary passes `None`: the one
/// beside it). Never exits the process itself.
pub fn main<I, T>(args: I, library: Option<PathBuf>) -> u8
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    if let Some(lib) = library {
        // One library per process: a second call with another one keeps the first.
        let _ = DEFAULT_LIBRARY.set(lib);
    }
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return u8::try_from(e.exit_code()).unwrap_or(2);
        }
    };
    if let Some(text) = &cli.max_unpacked {
        match crate::import::unpack::Limits::parse(text) {
            Ok(limits) => crate::import::unpack::set_limits(limits),
            Err(e) => {
                eprintln!("error: --max-unpacked {e}");
                return 2;
            }
        }
    }
    let result = match &cli.command {
        None => run(None, Path::new("dist"), Path::new("results"), 10, Path::new("presets/tuned")),
        Some(Command::Run { config, out, results, seeds, presets }) => {
            run(config.as_ref(), out, results, *seeds, presets)
        }
        Some(Command::Analyze { config, set, out, linear_model, operating_point, response, plant }) => {
            analyze_cmd(
                config.as_ref(),
                set,
                out,
                linear_model.as_ref(),
                operating_point.as_deref(),
                response.as_deref(),
                plant,
            )
        }
        Some(Command::Simulate { fmus, set, step, stop, csv, controller_interface, plant }) => {
            simulate_cmd(fmus, set, (*step, *stop), csv.as_ref(), controller_interface, plant)
        }
        Some(Command::Export {
            config,
            out,
            library,
            platforms,
            win64_library,
            aarch64_library,
            fmi_version,
            no_clocks,
            ssp,
            presets,
            plant,
        }) => export_cmd(
            config.as_ref(),
            out,
            library.as_ref(),
            platforms,
            win64_library.as_ref(),
            aarch64_library.as_ref(),
            (fmi_version, *no_clocks),
            *ssp,
            presets,
            plant,
        ),
        Some(Command::Tune {
            controller,
            out,
            fmus,
            iterations,
            start,
            start_from,
            min_phase_margin,
            max_sensitivity,
            response,
            objective,
            plant,
        }) => tune_cmd(
            controller,
            out.as_ref(),
            fmus,
            *iterations,
            start,
            start_from.as_ref(),
            tune::Floors { min_phase_margin: *min_phase_margin, max_sensitivity: *max_sensitivity },
            response.as_deref(),
            objective,
            plant,
        ),
    };
    let _ = std::io::stdout().flush();
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e}");
            1
        }
    }
}
