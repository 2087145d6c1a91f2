//! `wafer-fmu`: exports the FMUs and runs the paper's experiment through them (the
//! subcommands: [`wafer_fmu_tools::cli`]).

use std::process::ExitCode;

fn main() -> ExitCode {
    ExitCode::from(wafer_fmu_tools::cli::main(std::env::args_os(), None))
}
