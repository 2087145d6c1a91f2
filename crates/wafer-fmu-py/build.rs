//! Puts the FMU library's own shared library (`libwafer_fmu.so`, the binary inside every
//! archive) into the extension: `$WAFER_FMU_LIBRARY` when set (a library built already,
//! e.g. `target/release/libwafer_fmu.so`), else a nested `cargo build --release --lib -p
//! wafer-fmu` into a target folder of its own (the outer build holds the lock of its own
//! target folder). So `pip install .` from a clean clone needs nothing built before.

use std::path::{Path, PathBuf};
use std::process::Command;

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    let root = manifest.join("../..").canonicalize().unwrap();
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    println!("cargo:rerun-if-env-changed=WAFER_FMU_LIBRARY");
    let library = match std::env::var_os("WAFER_FMU_LIBRARY") {
        Some(p) => {
            let p = PathBuf::from(p);
            println!("cargo:rerun-if-changed={}", p.display());
            p
        }
        None => {
            for dir in
                ["src", "crates/wafer-core/src", "build.rs", "Cargo.toml", "Cargo.lock", "modelDescription"]
            {
                let p = root.join(dir);
                if p.exists() {
                    println!("cargo:rerun-if-changed={}", p.display());
                }
            }
            nested_build(&root, &out)
        }
    };
    let bytes = std::fs::read(&library)
        .unwrap_or_else(|e| panic!("cannot read the FMU library {}: {e}", library.display()));
    std::fs::write(out.join("libwafer_fmu.so"), bytes).unwrap();
}

/// `cargo build --release --lib -p wafer-fmu` into `<target>/wafer-fmu-py-library`.
fn nested_build(root: &Path, out: &Path) -> PathBuf {
    // OUT_DIR is <target>/<profile>/build/<pkg>-<hash>/out (or with a target triple).
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .or_else(|| out.ancestors().find(|a| a.join("CACHEDIR.TAG").is_file()).map(Path::to_path_buf))
        .unwrap_or_else(|| root.join("target"));
    let dir = target.join("wafer-fmu-py-library");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.current_dir(root).args(["build", "--release", "--lib", "-p", "wafer-fmu", "--target-dir"]).arg(&dir);
    // The outer build's settings for this crate are not the FMU library's.
    for (k, _) in std::env::vars_os() {
        let k = k.to_string_lossy().into_owned();
        if k.starts_with("CARGO_FEATURE_")
            || k.starts_with("CARGO_CFG_")
            || k.starts_with("CARGO_PKG_")
            || k.starts_with("DEP_")
            || k.starts_with("PYO3_")
            || [
                "CARGO_ENCODED_RUSTFLAGS",
                "CARGO_MANIFEST_DIR",
                "CARGO_MANIFEST_PATH",
                "CARGO_TARGET_DIR",
                "OUT_DIR",
                "TARGET",
                "HOST",
                "NUM_JOBS",
                "OPT_LEVEL",
                "PROFILE",
                "DEBUG",
                "RUSTC_LINKER",
                "CARGO_PRIMARY_PACKAGE",
                "CARGO_CRATE_NAME",
                "RUSTFLAGS",
            ]
            .contains(&k.as_str())
        {
            cmd.env_remove(&k);
        }
    }
    let status = cmd.status().expect("cannot run cargo for the FMU library");
    assert!(status.success(), "cargo build --release --lib -p wafer-fmu failed");
    let lib = dir.join("release").join("libwafer_fmu.so");
    assert!(lib.is_file(), "{} missing after the build", lib.display());
    lib
}
