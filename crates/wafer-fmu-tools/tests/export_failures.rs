//! The exporter when writing fails part-way: an archive's path is taken by a folder, so the
//! rename of its temporary file fails after the archives before it were written. The
//! exporter must exit non-zero with a message naming the path, and leave no partial
//! archive: no temporary file, and every `.fmu` in the folder a complete archive.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The repository root: the command runs where a user runs it (presets/, results/).
const REPO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

fn exporter() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_wafer-fmu"))
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn a_failing_write_leaves_no_partial_archive() {
    for blocked in ["ScanTrajectory.fmu", "WaferStagePlant.fmu", "WaferStageController.fmu"] {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        // A non-empty folder where the archive should go: rename(2) onto it fails.
        std::fs::create_dir_all(out.join(blocked).join("keep")).unwrap();
        let r =
            Command::new(exporter()).current_dir(REPO).args(["export", "--out"]).arg(&out).output().unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success(), "{blocked}: the export succeeded over a folder");
        assert!(err.contains(blocked), "{blocked}: the message does not name the path: {err:?}");
        let left = names(&out);
        assert!(
            left.iter().all(|n| !n.starts_with(".partial-") && !n.ends_with(".tmp")),
            "{blocked}: temporary files left behind: {left:?}"
        );
        assert!(out.join(blocked).join("keep").is_dir(), "{blocked}: the folder in the way was touched");
        for n in left.iter().filter(|n| n.ends_with(".fmu") && n.as_str() != blocked) {
            let p = out.join(n);
            wafer_fmu_tools::import::host::Fmu::open(&p)
                .unwrap_or_else(|e| panic!("{blocked}: {n} left behind is not a complete archive: {e}"));
        }
    }
}
