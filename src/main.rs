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

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        None => run(None, &PathBuf::from("dist")),
        Some(Command::Run { config, out }) => run(config.as_ref(), out),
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
