//! A small native FMI host: loads the three archives of a folder, FMI 2.0 or FMI 3.0
//! (unzipped, each binary of this platform opened from the archive: `binaries/linux64/<id>.so`
//! or `binaries/x86_64-linux/<id>.so`, and `binaries/win64/<id>.dll` or
//! `binaries/x86_64-windows/<id>.dll` in a Windows build), runs the closed loop with the
//! native master and writes its trace as CSV with every digit (shortest round-trip form).
//!
//! ```text
//! cargo run --release --example loop_trace -- DIR OUT.csv [--algorithm PID] [--seed 3] [--stop 6.796]
//! ```
//!
//! Built for `x86_64-pc-windows-gnu` and run under wine it checks the win64 DLLs:
//! `tests/python/test_win64.py` compares its trace with the linux64 build's.

use std::collections::BTreeMap;
use std::path::PathBuf;
use wafer_fmu::description::Start;
use wafer_fmu::models::wafer_stage_controller;
use wafer_fmu_tools::import::host::platform_folder;
use wafer_fmu_tools::master::{simulate, LoopFmus, LoopSetup};

fn usage() -> String {
    "usage: loop_trace DIR OUT.csv [--algorithm PID|SMC|FOSTA|ANN_FSA] [--seed N] [--stop SECONDS]".into()
}

fn main() -> Result<(), String> {
    let mut args = std::env::args().skip(1);
    let dir = PathBuf::from(args.next().ok_or_else(usage)?);
    let out = PathBuf::from(args.next().ok_or_else(usage)?);
    let mut setup = LoopSetup::default();
    while let Some(flag) = args.next() {
        let value = args.next().ok_or_else(|| format!("{flag} needs a value; {}", usage()))?;
        match flag.as_str() {
            "--algorithm" => {
                let en = wafer_stage_controller::MODEL
                    .enumerations
                    .iter()
                    .find(|e| e.name == "Algorithm")
                    .ok_or("the controller has no Algorithm enumeration")?;
                let (_, v, _) = en
                    .items
                    .iter()
                    .find(|(name, _, _)| *name == value)
                    .ok_or_else(|| format!("--algorithm {value}: expected PID, SMC, FOSTA or ANN_FSA"))?;
                setup.controller.insert("algorithm".into(), Start::Integer(*v as i32));
            }
            "--seed" => {
                let seed = value.parse().map_err(|_| format!("--seed {value}: not an integer"))?;
                setup.plant.insert("noise_seed".into(), Start::Integer(seed));
            }
            "--stop" => {
                setup.stop = Some(value.parse().map_err(|_| format!("--stop {value}: not a number"))?)
            }
            _ => return Err(format!("unknown option {flag}; {}", usage())),
        }
    }
    let fmus = LoopFmus::open(&dir)?;
    let trace = simulate(&fmus, &setup).map_err(|e| e.to_string())?;
    std::fs::write(&out, trace.to_csv()).map_err(|e| format!("cannot write {}: {e}", out.display()))?;
    let s = trace.summary();
    let settings: BTreeMap<&str, String> = [
        ("platform", platform_folder().to_string()),
        ("samples", trace.time.len().to_string()),
        ("rms_error_m", format!("{:e}", s.rms_error)),
        ("peak_error_m", format!("{:e}", s.peak_error)),
        ("rms_true_error_m", format!("{:e}", s.rms_true_error)),
        ("peak_true_error_m", format!("{:e}", s.peak_true_error)),
        ("rms_current_a", format!("{:e}", s.rms_current)),
    ]
    .into();
    let line: Vec<String> = settings.iter().map(|(k, v)| format!("{k}={v}")).collect();
    println!("{}", line.join(" "));
    Ok(())
}
