//! `wafer-fmu`: exports the FMUs and runs the experiment through them.
//!
//! * no arguments: the main job: export to `dist/` and run the closed loop;
//! * `export [--config FILE.toml] [--out DIR] [--library PATH]`: write the archives.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use wafer_fmu::description::Start;
use wafer_fmu::export::{config::Config, export, find_library};
use wafer_fmu::master::{simulate, LoopFmus, LoopSetup};

#[derive(Parser)]
#[command(name = "wafer-fmu", version, about = "FMI 2.0 wafer-stage FMUs: export and experiment")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Write ScanTrajectory.fmu, WaferStagePlant.fmu and WaferStageController.fmu.
    Export {
        /// Start-value overrides per model ([trajectory], [plant], [controller]).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Output folder.
        #[arg(long, default_value = "dist")]
        out: PathBuf,
        /// The crate's shared library (default: beside this executable).
        #[arg(long)]
        library: Option<PathBuf>,
    },
    /// Run one closed loop through exported archives and write its trace as CSV.
    Simulate {
        /// Folder with the three archives.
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
        /// Output CSV (time, reference, measured, position, error, current), full precision.
        #[arg(long)]
        csv: Option<PathBuf>,
    },
    /// Export to dist/ and run the closed loop through the archives (the default).
    Run {
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, default_value = "dist")]
        out: PathBuf,
    },
}

fn load_config(path: Option<&PathBuf>) -> Result<Config, String> {
    match path {
        None => Ok(Config::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| format!("cannot read {}: {e}", p.display()))?;
            Config::parse(&text, &p.display().to_string())
        }
    }
}

fn do_export(config: Option<&PathBuf>, out: &PathBuf, library: Option<&PathBuf>) -> Result<Config, String> {
    let cfg = load_config(config)?;
    for w in &cfg.warnings {
        eprintln!("warning: {w}");
    }
    let lib = match library {
        Some(l) => l.clone(),
        None => find_library()?,
    };
    for p in export(&cfg, &lib, out)? {
        println!("wrote {}", p.display());
    }
    Ok(cfg)
}

fn run(config: Option<&PathBuf>, out: &PathBuf) -> Result<(), String> {
    let cfg = do_export(config, out, None)?;
    let fmus = LoopFmus::open(out)?;
    println!();
    println!("closed loop through the archives (native master, h = 1 ms):");
    println!("{:<10} {:>12} {:>12} {:>12}", "algorithm", "RMS [um]", "peak [um]", "I_rms [A]");
    for (name, value) in [("PID", 1), ("SMC", 2), ("FOSTA", 3), ("ANN_FSA", 4)] {
        let mut setup = LoopSetup {
            trajectory: cfg.of("ScanTrajectory"),
            controller: cfg.of("WaferStageController"),
            plant: cfg.of("WaferStagePlant"),
            ..Default::default()
        };
        setup.controller.insert("algorithm".into(), Start::Integer(value));
        match simulate(&fmus, &setup) {
            Ok(trace) => {
                let s = trace.summary();
                println!(
                    "{:<10} {:>12.3} {:>12.3} {:>12.4}",
                    name,
                    s.rms_error * 1e6,
                    s.peak_error * 1e6,
                    s.rms_current
                );
            }
            Err(e) => println!("{name:<10} failed: {e}"),
        }
    }
    Ok(())
}

/// Parses MODEL.NAME=VALUE settings into a configuration-file text and checks it
/// like one.
fn settings(set: &[String]) -> Result<Config, String> {
    let mut sections: std::collections::BTreeMap<&str, Vec<String>> = Default::default();
    for s in set {
        let (key, value) = s.split_once('=').ok_or_else(|| format!("--set {s}: expected MODEL.NAME=VALUE"))?;
        let (model, name) = key.split_once('.').ok_or_else(|| format!("--set {s}: expected MODEL.NAME=VALUE"))?;
        let value = value.trim();
        let is_literal = value.parse::<f64>().is_ok() || value == "true" || value == "false";
        let v = if is_literal { value.to_string() } else { format!("{value:?}") };
        sections.entry(model).or_default().push(format!("{name} = {v}"));
    }
    let mut text = String::new();
    for (m, lines) in sections {
        text.push_str(&format!("[{m}]\n{}\n", lines.join("\n")));
    }
    Config::parse(&text, "--set")
}

fn simulate_cmd(fmus: &PathBuf, set: &[String], step: f64, stop: Option<f64>, csv: Option<&PathBuf>) -> Result<(), String> {
    let cfg = settings(set)?;
    let loaded = LoopFmus::open(fmus)?;
    let setup = LoopSetup {
        trajectory: cfg.of("ScanTrajectory"),
        controller: cfg.of("WaferStageController"),
        plant: cfg.of("WaferStagePlant"),
        step,
        stop,
    };
    let trace = simulate(&loaded, &setup).map_err(|e| e.to_string())?;
    let s = trace.summary();
    println!("rms_error_m={:e} peak_error_m={:e} rms_current_a={:e}", s.rms_error, s.peak_error, s.rms_current);
    if let Some(path) = csv {
        let mut out = String::from("time,reference,measured,position,error,current\n");
        for i in 0..trace.time.len() {
            out.push_str(&format!(
                "{:e},{:e},{:e},{:e},{:e},{:e}\n",
                trace.time[i], trace.reference[i], trace.measured[i], trace.position[i], trace.error[i], trace.current[i]
            ));
        }
        std::fs::write(path, out).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        None => run(None, &PathBuf::from("dist")),
        Some(Command::Run { config, out }) => run(config.as_ref(), out),
        Some(Command::Simulate { fmus, set, step, stop, csv }) => simulate_cmd(fmus, set, *step, *stop, csv.as_ref()),
        Some(Command::Export { config, out, library }) => {
            do_export(config.as_ref(), out, library.as_ref()).map(|_| ())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
