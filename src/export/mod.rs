//! The exporter: a checked configuration in, three `.fmu` archives out.

pub mod archive;
pub mod config;

use crate::description::xml::DefaultExperiment;
use crate::description::{ModelMeta, Start};
use crate::trajectory::{Trajectory, TrajectoryParams};
use archive::{archive_path, build, write_atomically, ArchiveSpec, Binary};
use config::Config;
use std::path::{Path, PathBuf};

/// File name of the shared library cargo builds for this crate on this platform.
pub const LIBRARY_FILE: &str = if cfg!(windows) { "wafer_fmu.dll" } else { "libwafer_fmu.so" };

/// Finds the crate's shared library: beside the running executable (`target/<profile>/`).
pub fn find_library() -> Result<PathBuf, String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot locate the running executable: {e}"))?;
    let mut dirs = vec![];
    if let Some(d) = exe.parent() {
        dirs.push(d.to_path_buf());
        if let Some(p) = d.parent() {
            dirs.push(p.to_path_buf()); // target/<profile>/ when run from deps/ or examples/
        }
    }
    for d in &dirs {
        let p = d.join(LIBRARY_FILE);
        if p.is_file() {
            return Ok(p);
        }
    }
    Err(format!(
        "cannot find {LIBRARY_FILE} beside {} (build it with `cargo build --release`, or pass --library)",
        exe.display()
    ))
}

/// The trajectory described by the configuration (for the default experiment's stop time).
pub fn trajectory_of(cfg: &Config) -> Result<Trajectory, String> {
    let mut p = TrajectoryParams::default();
    for (k, v) in cfg.of("ScanTrajectory") {
        match (k.as_str(), v) {
            ("scan_length", Start::Real(x)) => p.scan_length = x,
            ("scan_velocity", Start::Real(x)) => p.scan_velocity = x,
            ("max_acceleration", Start::Real(x)) => p.max_acceleration = x,
            ("max_jerk", Start::Real(x)) => p.max_jerk = x,
            ("dwell_time", Start::Real(x)) => p.dwell_time = x,
            ("cycles", Start::Integer(c)) => p.cycles = c.max(1) as u32,
            _ => {}
        }
    }
    Trajectory::new(p).map_err(|e| e.to_string())
}

/// Writes the three archives into `out` and returns their paths.
pub fn export(cfg: &Config, library: &Path, out: &Path) -> Result<Vec<PathBuf>, String> {
    let bytes =
        std::fs::read(library).map_err(|e| format!("cannot read the library {}: {e}", library.display()))?;
    let binaries = [Binary { platform: "linux64", extension: "so", bytes }];
    // Rounded to 1 ns so that the XML shows 6.796, not 6.795999999999999.
    let duration = (trajectory_of(cfg)?.duration() * 1e9).round() / 1e9;
    let experiment = DefaultExperiment { start_time: 0.0, stop_time: duration, step_size: 1e-3 };
    let mut archives = Vec::new();
    for model in ModelMeta::all() {
        let spec = ArchiveSpec {
            model,
            overrides: cfg.of(model.model_identifier),
            experiment: Some(experiment),
            binaries: &binaries,
            extra: vec![],
        };
        archives.push((archive_path(out, model), build(&spec)?));
    }
    std::fs::create_dir_all(out)
        .map_err(|e| format!("cannot create the output folder {}: {e}", out.display()))?;
    for (path, bytes) in &archives {
        write_atomically(path, bytes)?;
    }
    Ok(archives.into_iter().map(|(p, _)| p).collect())
}
