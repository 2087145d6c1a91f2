//! The aarch64-linux platform through the `wafer-fmu export` command line, without the cross
//! toolchain: a stand-in library (this build's linux64 library with its ELF machine set to
//! AArch64, which carries every model's GUID as a real aarch64 build does) goes into the FMI
//! 3.0 archives as `binaries/aarch64-linux/<id>.so` and into no FMI 2.0 archive; FMI 2.0
//! alone, a wrong library and a missing one are refused before any file is written, with
//! messages that name the folder, the file, the build command and the option.
//! `tests/python/test_aarch64.py` runs the real cross-built library under qemu-user.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root: the command runs where a user runs it.
const REPO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

fn exporter() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_wafer-fmu"))
}

fn export(args: &[&str], out: &Path) -> Output {
    Command::new(exporter())
        .current_dir(REPO)
        .arg("export")
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// Every file under `dir`, as paths relative to it, sorted.
fn files_under(dir: &Path) -> Vec<String> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.push(p.strip_prefix(root).unwrap_or(&p).display().to_string());
            }
        }
    }
    let mut v = Vec::new();
    walk(dir, dir, &mut v);
    v.sort();
    v
}

fn zip_names(archive: &Path) -> Vec<String> {
    let zip = zip::ZipArchive::new(std::fs::File::open(archive).unwrap()).unwrap();
    zip.file_names().map(|n| n.unwrap().into_owned()).collect()
}

fn entry(archive: &Path, name: &str) -> Vec<u8> {
    let mut zip = zip::ZipArchive::new(std::fs::File::open(archive).unwrap()).unwrap();
    let mut f = zip.by_name(name).unwrap_or_else(|e| panic!("{}: no {name}: {e}", archive.display()));
    let mut out = Vec::new();
    f.read_to_end(&mut out).unwrap();
    out
}

/// This build's linux64 library with `e_machine` = EM_AARCH64 (183), written to `dir`.
fn stand_in_aarch64_library(dir: &Path) -> PathBuf {
    let mut bytes = std::fs::read(wafer_fmu_tools::export::find_library().unwrap()).unwrap();
    assert_eq!(&bytes[18..20], &62u16.to_le_bytes(), "not an x86-64 ELF");
    bytes[18..20].copy_from_slice(&183u16.to_le_bytes());
    let path = dir.join("libwafer_fmu.so");
    std::fs::write(&path, bytes).unwrap();
    path
}

const MODELS: [&str; 4] = ["ScanTrajectory", "WaferStagePlant", "WaferStageController", "WaferStageTestbed"];

#[test]
fn fmi3_archives_get_the_aarch64_binary_and_fmi2_archives_none() {
    let tmp = tempfile::tempdir().unwrap();
    let lib = stand_in_aarch64_library(tmp.path());
    let out = tmp.path().join("out");
    let r = export(
        &[
            "--fmi-version",
            "2,3",
            "--platforms",
            "aarch64-linux,linux64",
            "--aarch64-library",
            lib.to_str().unwrap(),
        ],
        &out,
    );
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(
        stderr.contains(
            "warning: the FMI 2.0 archives carry no aarch64-linux binary: FMI 2.0 names no binaries folder"
        ),
        "{stderr}"
    );
    let lib_bytes = std::fs::read(&lib).unwrap();
    for model in MODELS {
        let a3 = out.join("fmi3").join(format!("{model}.fmu"));
        let names = zip_names(&a3);
        let binaries: Vec<&String> = names.iter().filter(|n| n.starts_with("binaries/")).collect();
        assert_eq!(
            binaries,
            [&format!("binaries/x86_64-linux/{model}.so"), &format!("binaries/aarch64-linux/{model}.so")],
            "{model}"
        );
        assert_eq!(entry(&a3, &format!("binaries/aarch64-linux/{model}.so")), lib_bytes, "{model}");
        let doc = String::from_utf8(entry(&a3, "documentation/index.html")).unwrap();
        assert!(
            doc.contains(&format!(
                "<code>binaries/x86_64-linux/{model}.so</code>; <code>binaries/x86_64-windows/{model}.dll</code> \
                 and <code>binaries/aarch64-linux/{model}.so</code> when exported with \
                 <code>--platforms linux64,win64,aarch64-linux</code>"
            )),
            "{model}: the FMI 3.0 page does not name the aarch64 binary"
        );
        let a2 = out.join("fmi2").join(format!("{model}.fmu"));
        let binaries: Vec<String> =
            zip_names(&a2).into_iter().filter(|n| n.starts_with("binaries/")).collect();
        assert_eq!(binaries, [format!("binaries/linux64/{model}.so")], "{model}");
        let doc = String::from_utf8(entry(&a2, "documentation/index.html")).unwrap();
        assert!(
            doc.contains(&format!(
                "FMI 2.0 names no folder for aarch64-linux: its binary, <code>binaries/aarch64-linux/{model}.so</code>, \
                 is in the FMI 3.0 archive"
            )),
            "{model}: the FMI 2.0 page does not say where the aarch64 binary is"
        );
    }
    // Rebuilt from the same inputs: byte-identical.
    let again = tmp.path().join("again");
    let r = export(
        &[
            "--fmi-version",
            "2,3",
            "--platforms",
            "linux64,aarch64-linux",
            "--aarch64-library",
            lib.to_str().unwrap(),
        ],
        &again,
    );
    assert!(r.status.success());
    assert_eq!(files_under(&out).len(), 8);
    for f in files_under(&out) {
        assert_eq!(std::fs::read(out.join(&f)).unwrap(), std::fs::read(again.join(&f)).unwrap(), "{f}");
    }
}

#[test]
fn aarch64_alone_in_fmi3_archives() {
    let tmp = tempfile::tempdir().unwrap();
    let lib = stand_in_aarch64_library(tmp.path());
    let out = tmp.path().join("out");
    let r = export(
        &["--fmi-version", "3", "--platforms", "aarch64-linux", "--aarch64-library", lib.to_str().unwrap()],
        &out,
    );
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(!String::from_utf8_lossy(&r.stderr).contains("carry no"), "a notice without an FMI 2.0 archive");
    let names = zip_names(&out.join("WaferStagePlant.fmu"));
    let binaries: Vec<&String> = names.iter().filter(|n| n.starts_with("binaries/")).collect();
    assert_eq!(binaries, ["binaries/aarch64-linux/WaferStagePlant.so"]);
}

#[test]
fn platform_lists_that_fmi2_cannot_carry_are_refused_before_any_file_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let lib = stand_in_aarch64_library(tmp.path());
    let lib = lib.to_str().unwrap();
    for (args, needle) in [
        (
            vec!["--platforms", "linux64,win64,aarch64-linux", "--aarch64-library", lib],
            "--platforms aarch64-linux: FMI 2.0 names no binaries folder for aarch64-linux (its platforms are \
             linux32, linux64, win32, win64 and darwin64)",
        ),
        (vec!["--fmi-version", "2", "--platforms", "aarch64-linux"], "export FMI 3.0 archives with --fmi-version 3 (or 2,3)"),
        (
            vec!["--fmi-version", "2,3", "--platforms", "aarch64-linux", "--aarch64-library", lib],
            "the FMI 2.0 archives would have no binary",
        ),
        (vec!["--fmi-version", "3", "--platforms", "linux64,aarch64"], "unknown platform \"aarch64\"; expected a comma-separated list of linux64, win64, aarch64-linux"),
    ] {
        let out = tmp.path().join("out");
        let r = export(&args, &out);
        assert!(!r.status.success(), "{args:?} was accepted");
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(err.contains(needle), "{args:?}: {err:?} does not mention {needle:?}");
        assert!(files_under(&out).is_empty(), "{args:?}: files written: {:?}", files_under(&out));
    }
}

#[test]
fn wrong_aarch64_libraries_are_refused_before_any_file_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let linux_so = wafer_fmu_tools::export::find_library().unwrap();
    let text = tmp.path().join("text.so");
    std::fs::write(&text, "not a library").unwrap();
    let missing = tmp.path().join("missing").join("libwafer_fmu.so");
    for (lib, needle) in [
        (missing.clone(), format!("cannot read the aarch64-linux library {}", missing.display())),
        (
            text.clone(),
            format!("{} is not an aarch64-linux shared library (expected an AArch64 ELF", text.display()),
        ),
        (linux_so.clone(), format!("{} is not an aarch64-linux shared library", linux_so.display())),
    ] {
        let out = tmp.path().join("out");
        let r = export(
            &[
                "--fmi-version",
                "2,3",
                "--platforms",
                "linux64,aarch64-linux",
                "--aarch64-library",
                lib.to_str().unwrap(),
            ],
            &out,
        );
        assert!(!r.status.success(), "{} was accepted", lib.display());
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(err.contains(&needle), "{err:?} does not mention {needle:?}");
        assert!(files_under(&out).is_empty(), "{}: files written", lib.display());
    }
}

#[test]
fn without_a_cross_compiled_library_the_message_names_the_expected_file_and_the_build() {
    // The exporter looks for target/aarch64-unknown-linux-gnu/release/libwafer_fmu.so in its
    // own target folder: a copy of it in a folder without one finds none.
    let tmp = tempfile::tempdir().unwrap();
    let bin = tmp.path().join("target").join("release");
    std::fs::create_dir_all(&bin).unwrap();
    std::fs::copy(exporter(), bin.join("wafer-fmu")).unwrap();
    std::fs::copy(
        wafer_fmu_tools::export::find_library().unwrap(),
        bin.join(wafer_fmu_tools::export::LIBRARY_FILE),
    )
    .unwrap();
    let out = tmp.path().join("out");
    let r = Command::new(bin.join("wafer-fmu"))
        .args(["export", "--fmi-version", "3", "--platforms", "linux64,aarch64-linux", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    let expected =
        tmp.path().join("target").join("aarch64-unknown-linux-gnu").join("release").join("libwafer_fmu.so");
    assert!(
        err.contains(&format!(
            "the aarch64-linux binaries need the library {}, which does not exist",
            expected.display()
        )),
        "{err}"
    );
    assert!(err.contains("rustup target add aarch64-unknown-linux-gnu"), "{err}");
    assert!(
        err.contains("cargo build --release -p wafer-fmu --lib --target aarch64-unknown-linux-gnu"),
        "{err}"
    );
    assert!(err.contains("or pass --aarch64-library PATH"), "{err}");
    assert!(files_under(&out).is_empty());
    // Once cargo's file is there, it is taken by default.
    let cross = expected.parent().unwrap();
    std::fs::create_dir_all(cross).unwrap();
    stand_in_aarch64_library(cross);
    let r = Command::new(bin.join("wafer-fmu"))
        .args(["export", "--fmi-version", "3", "--platforms", "linux64,aarch64-linux", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(zip_names(&out.join("ScanTrajectory.fmu"))
        .contains(&"binaries/aarch64-linux/ScanTrajectory.so".to_string()));
}
