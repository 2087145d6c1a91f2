//! Exports the three FMUs to a temporary folder and runs the closed loop through them with
//! each algorithm, on the default plant and with a 20 % heavier stage: the library used
//! from Rust, the way the main job uses it.
//!
//! `cargo run --release --example closed_loop`

use std::collections::BTreeMap;
use wafer_fmu::description::Start;
use wafer_fmu_tools::export::{config::Config, export, find_library};
use wafer_fmu_tools::master::{simulate, LoopFmus, LoopSetup};

fn main() -> Result<(), String> {
    let lib = find_library()?;
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    export(&Config::default(), &lib, dir.path())?;
    let fmus = LoopFmus::open(dir.path())?;
    println!("{:<8} {:>16} {:>22}", "", "default plant", "mass 12 kg (+20 %)");
    for (name, algorithm) in [("PID", 1), ("SMC", 2), ("FOSTA", 3), ("ANN_FSA", 4)] {
        let mut row = vec![];
        for mass in [10.0, 12.0] {
            let setup = LoopSetup {
                controller: BTreeMap::from([("algorithm".to_string(), Start::Integer(algorithm))]),
                plant: BTreeMap::from([("mass".to_string(), Start::Real(mass))]),
                ..Default::default()
            };
            let s = simulate(&fmus, &setup).map_err(|e| e.to_string())?.summary();
            row.push(format!("{:.3} um RMS", s.rms_error * 1e6));
        }
        println!("{name:<8} {:>16} {:>22}", row[0], row[1]);
    }
    Ok(())
}
