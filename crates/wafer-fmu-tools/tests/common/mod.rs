//! Shared helpers of the tools' integration tests.

use wafer_fmu::description::FmiVersion;
use wafer_fmu_tools::export::config::Config;
use wafer_fmu_tools::export::{export_with, find_library, ExportOptions, Platform};

/// The archives of FMI `version`, exported with the default configuration and the built
/// library into a new temporary folder.
pub fn export(version: FmiVersion) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let opts = ExportOptions {
        libraries: vec![(Platform::Linux64, find_library().unwrap())],
        versions: vec![version],
        ..Default::default()
    };
    export_with(&Config::default(), &opts, dir.path()).unwrap();
    dir
}
