//! The exporter's documentation pages, SSP package and platform options, through the
//! `wafer-fmu export` command line: what goes into the archives, that rebuilds are
//! byte-identical, and that a missing or wrong Windows library stops the export with a
//! message naming the file and the build command, before any file is written.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::Command;
use wafer_fmu::description::ModelMeta;
use wafer_fmu_tools::description::html::{self, DOCUMENTATION_FILE};
use wafer_fmu_tools::export::config::Config;
use wafer_fmu_tools::export::{default_experiment, ssp, Platform};

/// The repository root: the command runs where a user runs it (presets/, results/).
const REPO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

fn exporter() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_wafer-fmu"))
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|r| r.flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect())
        .unwrap_or_default();
    v.sort();
    v
}

fn entry(archive: &Path, name: &str) -> Vec<u8> {
    let mut zip = zip::ZipArchive::new(std::fs::File::open(archive).unwrap()).unwrap();
    let mut f = zip.by_name(name).unwrap_or_else(|e| panic!("{}: no {name}: {e}", archive.display()));
    let mut out = Vec::new();
    f.read_to_end(&mut out).unwrap();
    out
}

fn files_in_zip(archive: &Path) -> Vec<String> {
    let zip = zip::ZipArchive::new(std::fs::File::open(archive).unwrap()).unwrap();
    zip.file_names().map(|n| n.unwrap().into_owned()).collect()
}

fn export(args: &[&str], out: &Path) -> std::process::Output {
    Command::new(exporter())
        .current_dir(REPO)
        .arg("export")
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn every_archive_carries_its_documentation_with_the_configured_start_values() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg_text = "[plant]\nmass = 12.5\n[controller]\nalgorithm = \"PID\"\n";
    let cfg_path = tmp.path().join("cfg.toml");
    std::fs::write(&cfg_path, cfg_text).unwrap();
    let out = tmp.path().join("out");
    let r = export(&["--config", cfg_path.to_str().unwrap()], &out);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let cfg = Config::parse(cfg_text, "t").unwrap();
    let experiment = default_experiment(&cfg).unwrap();
    for model in ModelMeta::all() {
        let archive = out.join(format!("{}.fmu", model.model_identifier));
        let page = String::from_utf8(entry(&archive, DOCUMENTATION_FILE)).unwrap();
        assert_eq!(page, html::render(model, &cfg.of(model.model_identifier), Some(experiment)));
    }
    let plant = String::from_utf8(entry(&out.join("WaferStagePlant.fmu"), DOCUMENTATION_FILE)).unwrap();
    assert!(plant.contains("<tr id=\"v-mass\" class=\"override\" data-start=\"12.5\">"));
    let ctrl = String::from_utf8(entry(&out.join("WaferStageController.fmu"), DOCUMENTATION_FILE)).unwrap();
    assert!(ctrl.contains("data-start=\"1\"") && ctrl.contains("1 (PID)"));
    // The XML of the same archive has the same start value.
    let xml = String::from_utf8(entry(&out.join("WaferStagePlant.fmu"), "modelDescription.xml")).unwrap();
    assert!(xml.contains("start=\"12.5\""));
}

#[test]
fn ssp_package_is_written_on_request_and_rebuilt_byte_identical() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    for out in [&a, &b] {
        let r = export(&["--ssp"], out);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        assert!(String::from_utf8_lossy(&r.stdout)
            .contains(&format!("wrote {}", out.join(ssp::SSP_FILE).display())));
    }
    for name in files_in(&a) {
        assert_eq!(
            std::fs::read(a.join(&name)).unwrap(),
            std::fs::read(b.join(&name)).unwrap(),
            "{name} differs"
        );
    }
    assert!(files_in(&a).contains(&ssp::SSP_FILE.to_string()));
    let ssd = String::from_utf8(entry(&a.join(ssp::SSP_FILE), "SystemStructure.ssd")).unwrap();
    assert!(ssd.contains("<osp:FixedStepAlgorithm baseStepSize=\"0.001\"/>"), "{ssd}");
    assert!(ssd.contains("<ssd:ParameterBinding source=\"parameters/plant_case1.ssv\"/>"), "{ssd}");
    let names = files_in_zip(&a.join(ssp::SSP_FILE));
    for variant in ["SystemStructure.ssd", "Case2_paper.ssd", "Case1_tuned.ssd", "Case2_tuned.ssd"] {
        assert!(names.contains(&variant.to_string()), "{variant} missing from {names:?}");
    }
    let case2 = String::from_utf8(entry(&a.join(ssp::SSP_FILE), "parameters/plant_case2.ssv")).unwrap();
    assert!(
        case2.contains("<ssv:Parameter name=\"disturbance_amplitude\"><ssv:Real value=\"0.03\"/>"),
        "{case2}"
    );
    for id in ["ScanTrajectory", "WaferStageController", "WaferStagePlant"] {
        assert_eq!(
            entry(&a.join(ssp::SSP_FILE), &format!("resources/{id}.fmu")),
            std::fs::read(a.join(format!("{id}.fmu"))).unwrap(),
            "{id} inside the SSP differs from the single archive"
        );
    }
    let c = tmp.path().join("c");
    assert!(export(&[], &c).status.success());
    assert!(
        !files_in(&c).contains(&ssp::SSP_FILE.to_string()),
        "--ssp not given, but the package was written"
    );
}

#[test]
fn platform_lists_are_parsed_and_checked() {
    assert_eq!(Platform::parse_list("linux64").unwrap(), [Platform::Linux64]);
    assert_eq!(Platform::parse_list("win64, linux64,win64").unwrap(), [Platform::Linux64, Platform::Win64]);
    assert!(Platform::parse_list("").unwrap_err().contains("no platform"));
    let tmp = tempfile::tempdir().unwrap();
    let r = export(&["--platforms", "linux64,darwin64"], tmp.path());
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("unknown platform \"darwin64\""));
    assert!(files_in(tmp.path()).is_empty());
}

fn fake_pe_dll() -> Vec<u8> {
    let mut b = vec![0u8; 0x40 + 24];
    b[..2].copy_from_slice(b"MZ");
    b[0x3c..0x40].copy_from_slice(&0x40u32.to_le_bytes());
    b[0x40..0x44].copy_from_slice(b"PE\0\0");
    b[0x44..0x46].copy_from_slice(&0x8664u16.to_le_bytes());
    b[0x40 + 22..0x40 + 24].copy_from_slice(&0x2022u16.to_le_bytes()); // DLL | executable | large address
    b
}

#[test]
fn wrong_or_missing_windows_libraries_stop_the_export_before_any_file_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let linux_so = wafer_fmu_tools::export::find_library().unwrap();
    let not_pe = tmp.path().join("text.dll");
    std::fs::write(&not_pe, "not a library").unwrap();
    let foreign = tmp.path().join("foreign.dll");
    std::fs::write(&foreign, fake_pe_dll()).unwrap();
    let missing = tmp.path().join("missing").join("wafer_fmu.dll");
    for (dll, needle) in [
        (missing.clone(), format!("cannot read the win64 library {}", missing.display())),
        (not_pe.clone(), format!("{} is not a win64 shared library", not_pe.display())),
        (linux_so.clone(), format!("{} is not a win64 shared library", linux_so.display())),
        (foreign.clone(), "was built from other model descriptions".to_string()),
    ] {
        let out = tmp.path().join("out");
        let r = export(
            &["--platforms", "linux64,win64", "--win64-library", dll.to_str().unwrap(), "--ssp"],
            &out,
        );
        assert!(!r.status.success(), "{} was accepted", dll.display());
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(err.contains(&needle), "{err:?} does not mention {needle:?}");
        assert!(files_in(&out).is_empty(), "{}: files written: {:?}", dll.display(), files_in(&out));
    }
    // The foreign DLL's message names the build command.
    let r = export(
        &["--platforms", "win64", "--win64-library", foreign.to_str().unwrap()],
        &tmp.path().join("o"),
    );
    assert!(String::from_utf8_lossy(&r.stderr)
        .contains("cargo build --release -p wafer-fmu --lib --target x86_64-pc-windows-gnu"));
}

#[test]
fn without_a_cross_compiled_dll_the_message_names_the_expected_file_and_the_build() {
    // The exporter looks for target/x86_64-pc-windows-gnu/release/wafer_fmu.dll in its own
    // target folder: a copy of it in a folder without one finds none.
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
        .args(["export", "--platforms", "linux64,win64", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    let expected =
        tmp.path().join("target").join("x86_64-pc-windows-gnu").join("release").join("wafer_fmu.dll");
    assert!(err.contains(&format!("{}, which does not exist", expected.display())), "{err}");
    assert!(err.contains("rustup target add x86_64-pc-windows-gnu"), "{err}");
    assert!(err.contains("cargo build --release -p wafer-fmu --lib --target x86_64-pc-windows-gnu"), "{err}");
    assert!(files_in(&out).is_empty());
    // linux64 alone still works from there.
    let r = Command::new(bin.join("wafer-fmu")).args(["export", "--out"]).arg(&out).output().unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let names: BTreeMap<String, ()> = files_in(&out).into_iter().map(|n| (n, ())).collect();
    assert!(names.contains_key("WaferStageController.fmu"));
}

#[test]
fn binaries_built_from_other_model_descriptions_are_refused() {
    let so = wafer_fmu_tools::export::find_library().unwrap();
    let bytes = std::fs::read(&so).unwrap();
    Platform::Linux64.check_library(&bytes, &so).unwrap();
    // The same ELF with one model's GUID changed, as a stale build would have it.
    let model = ModelMeta::by_identifier("WaferStagePlant").unwrap();
    let mut stale = bytes.clone();
    let g = model.guid.as_bytes();
    let mut n = 0;
    for i in 0..stale.len() - g.len() {
        if &stale[i..i + g.len()] == g {
            stale[i + 1] = if stale[i + 1] == b'0' { b'1' } else { b'0' };
            n += 1;
        }
    }
    assert!(n > 0, "the GUID is not in the library");
    let e = Platform::Linux64.check_library(&stale, &so).unwrap_err();
    assert!(
        e.contains(model.guid) && e.contains("WaferStagePlant") && e.contains("cargo build --release"),
        "{e}"
    );
    assert!(Platform::Win64.check_library(&bytes, &so).unwrap_err().contains("not a win64 shared library"));
}

#[test]
fn archives_are_readable_by_everyone_and_name_the_source_revision() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("dist");
    let r = export(&["--ssp"], &out);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    // The process umask, from /proc (reading it with umask(2) would race with other tests).
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let umask = status
        .lines()
        .find_map(|l| l.strip_prefix("Umask:"))
        .map(|m| u32::from_str_radix(m.trim(), 8).unwrap())
        .unwrap();
    use std::os::unix::fs::PermissionsExt;
    for name in files_in(&out) {
        let mode = std::fs::metadata(out.join(&name)).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o644 & !umask, "{name}: mode {mode:o} under umask {umask:o}");
    }
    let xml = String::from_utf8(entry(&out.join("WaferStagePlant.fmu"), "modelDescription.xml")).unwrap();
    let revision = wafer_fmu::description::REVISION;
    assert!(revision.len() == 12 || revision == "unknown", "{revision}");
    assert!(
        xml.contains(&format!(
            "generationTool=\"wafer-fmu {} (revision {revision})\"",
            env!("CARGO_PKG_VERSION")
        )),
        "{}",
        &xml[..400]
    );
}

/// The notice that the paper's gains lie outside Theorem 1 is written into the pages of
/// the archives it concerns (the controller and the testbed), printed by the exporter, and
/// gone with `preset = "theorem"`.
#[test]
fn the_theorem_notice_is_on_the_documentation_page_and_printed_by_the_exporter() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("default");
    let r = export(&[], &out);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(stderr.contains("warning: [controller] ANN_FSA") && stderr.contains("Theorem 1"), "{stderr}");
    for (id, has) in [
        ("WaferStageController", true),
        ("WaferStageTestbed", true),
        ("WaferStagePlant", false),
        ("ScanTrajectory", false),
    ] {
        let page = String::from_utf8(entry(&out.join(format!("{id}.fmu")), DOCUMENTATION_FILE)).unwrap();
        assert_eq!(page.contains("<h2 id=\"notices\">Notices</h2>"), has, "{id}");
        assert_eq!(page.contains("the stability proof does not cover these gains"), has, "{id}");
    }
    let cfg_path = tmp.path().join("theorem.toml");
    std::fs::write(&cfg_path, "[controller]\npreset = \"theorem\"\n").unwrap();
    let out = tmp.path().join("theorem");
    let r = export(&["--config", cfg_path.to_str().unwrap()], &out);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(!String::from_utf8_lossy(&r.stderr).contains("Theorem 1"));
    for id in ["WaferStageController", "WaferStageTestbed"] {
        let page = String::from_utf8(entry(&out.join(format!("{id}.fmu")), DOCUMENTATION_FILE)).unwrap();
        assert!(!page.contains("id=\"notices\""), "{id}");
    }
}
