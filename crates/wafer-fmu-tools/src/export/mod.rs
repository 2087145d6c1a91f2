//! The exporter: a checked configuration in, one `.fmu` archive per model and FMI version
//! out, each with its `documentation/index.html`, the binaries of the requested platforms
//! and, on request, the SSP package of the closed loop (`WaferStageLoop.ssp`, of the FMI 2.0
//! archives). One binary serves both versions. The platforms are one table
//! ([`Platform::spec`]): linux64 (`x86_64-linux` in FMI 3.0 archives), win64
//! (`x86_64-windows`) and aarch64-linux, the last two from their cross-compiled libraries;
//! FMI 2.0 names no aarch64 platform, so aarch64-linux binaries go into FMI 3.0 archives
//! only, as in the Modelica Reference-FMUs.

pub mod archive;
pub mod config;
pub mod ssp;

use crate::description::html;
use crate::description::xml::DefaultExperiment;
use crate::description::{FmiVersion, ModelMeta, Start};
use crate::import::description::Description;
use crate::master::{LoopFmus, PlantMap};
use archive::{archive_path, build, write_atomically, ArchiveSpec, Binary};
use config::Config;
use std::path::{Path, PathBuf};
use wafer_core::trajectory::{Trajectory, TrajectoryParams};

/// File name of the shared library cargo builds for this crate on this platform.
pub const LIBRARY_FILE: &str = if cfg!(windows) { "wafer_fmu.dll" } else { "libwafer_fmu.so" };

/// Finds the crate's shared library near the running executable: cargo puts it in
/// `target/<profile>/` (beside the `wafer-fmu` binary) and, for test builds, only in
/// `target/<profile>/deps/`; examples run from `target/<profile>/examples/`.
pub fn find_library() -> Result<PathBuf, String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot locate the running executable: {e}"))?;
    let dir = exe.parent().ok_or("the running executable has no folder")?;
    find_library_near(dir)
}

/// Finds the crate's shared library in `dir`, `dir/deps`, `dir/..` or `dir/../deps`.
pub fn find_library_near(dir: &Path) -> Result<PathBuf, String> {
    let mut dirs = vec![dir.to_path_buf(), dir.join("deps")];
    if let Some(p) = dir.parent() {
        dirs.push(p.to_path_buf());
        dirs.push(p.join("deps"));
    }
    dirs.iter().map(|d| d.join(LIBRARY_FILE)).find(|p| p.is_file()).ok_or_else(|| {
        format!(
            "cannot find {LIBRARY_FILE} in {} or beside it (build it with `cargo build --release`, or pass --library)",
            dir.display()
        )
    })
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

/// A platform the exporter packages a binary for. Everything the exporter and the hosts
/// know of it (its `--platforms` name, its folders in FMI 2.0 and FMI 3.0 archives, the Rust
/// target and the library cargo builds for it, the export option that names that library
/// and the command that builds it) is its row of [`Platform::spec`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Platform {
    Linux64,
    Win64,
    Aarch64Linux,
}

/// The binary format a platform's library must have, checked on its header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BinaryFormat {
    /// A 64-bit little-endian ELF shared object (`ET_DYN`) of the machine `e_machine`.
    Elf { machine: u16 },
    /// A PE image with the DLL characteristic, of the machine of its COFF header.
    PeDll { machine: u16 },
}

/// One row of the platform table: see [`Platform`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlatformSpec {
    /// The name `--platforms` takes.
    pub name: &'static str,
    /// The folder under `binaries/` of an FMI 2.0 archive; `None` where FMI 2.0 names no
    /// platform (aarch64: the standard's folders are linux32, linux64, win32, win64 and
    /// darwin64, and the Modelica Reference-FMUs put aarch64 binaries into their FMI 3.0
    /// archives only).
    pub fmi2_folder: Option<&'static str>,
    /// The FMI 3.0 platform tuple `<arch>-<os>`, the folder under `binaries/` of an FMI 3.0
    /// archive.
    pub fmi3_folder: &'static str,
    /// The shared library's extension.
    pub extension: &'static str,
    /// The Rust target of the cross build, whose library cargo writes to
    /// `target/<cross_target>/release/`; `None` for the native build (`target/release/`).
    pub cross_target: Option<&'static str>,
    /// The library's file name as cargo builds it.
    pub library_file: &'static str,
    /// The `wafer-fmu export` option that names the library.
    pub library_option: &'static str,
    /// How to build the library on a Debian machine.
    pub build: &'static str,
    /// What the library's header must say.
    pub format: BinaryFormat,
    /// That format in words, for messages.
    pub format_name: &'static str,
}

/// The Rust target whose `cdylib` becomes `binaries/win64/<id>.dll`.
pub const WINDOWS_TARGET: &str = "x86_64-pc-windows-gnu";

/// The Rust target whose `cdylib` becomes `binaries/aarch64-linux/<id>.so` (FMI 3.0).
pub const AARCH64_TARGET: &str = "aarch64-unknown-linux-gnu";

/// ELF `e_machine` of x86-64 (`EM_X86_64`).
const EM_X86_64: u16 = 62;
/// ELF `e_machine` of 64-bit ARM (`EM_AARCH64`).
const EM_AARCH64: u16 = 183;
/// COFF machine of x86-64 (`IMAGE_FILE_MACHINE_AMD64`).
const IMAGE_FILE_MACHINE_AMD64: u16 = 0x8664;

/// The platform table, in [`Platform`]'s order (and archive order).
const SPECS: [PlatformSpec; 3] = [
    PlatformSpec {
        name: "linux64",
        fmi2_folder: Some("linux64"),
        fmi3_folder: "x86_64-linux",
        extension: "so",
        cross_target: None,
        library_file: "libwafer_fmu.so",
        library_option: "--library",
        build: "cargo build --release",
        format: BinaryFormat::Elf { machine: EM_X86_64 },
        format_name: "an x86-64 ELF shared object",
    },
    PlatformSpec {
        name: "win64",
        fmi2_folder: Some("win64"),
        fmi3_folder: "x86_64-windows",
        extension: "dll",
        cross_target: Some(WINDOWS_TARGET),
        library_file: "wafer_fmu.dll",
        library_option: "--win64-library",
        build: "rustup target add x86_64-pc-windows-gnu && apt-get install gcc-mingw-w64-x86-64 \
                && cargo build --release -p wafer-fmu --lib --target x86_64-pc-windows-gnu \
                (the linker is set in .cargo/config.toml)",
        format: BinaryFormat::PeDll { machine: IMAGE_FILE_MACHINE_AMD64 },
        format_name: "an x86-64 PE DLL",
    },
    PlatformSpec {
        name: "aarch64-linux",
        fmi2_folder: None,
        fmi3_folder: "aarch64-linux",
        extension: "so",
        cross_target: Some(AARCH64_TARGET),
        library_file: "libwafer_fmu.so",
        library_option: "--aarch64-library",
        build: "rustup target add aarch64-unknown-linux-gnu && apt-get install gcc-aarch64-linux-gnu \
                libc6-dev-arm64-cross && cargo build --release -p wafer-fmu --lib --target \
                aarch64-unknown-linux-gnu (the linker is set in .cargo/config.toml)",
        format: BinaryFormat::Elf { machine: EM_AARCH64 },
        format_name: "an AArch64 ELF shared object",
    },
];

impl Platform {
    /// Every platform, in archive order.
    pub const ALL: [Platform; 3] = [Platform::Linux64, Platform::Win64, Platform::Aarch64Linux];

    /// The platform this program runs on, whose binaries its hosts load: aarch64-linux on a
    /// 64-bit ARM Linux, win64 on Windows, linux64 elsewhere.
    pub const HOST: Platform = if cfg!(all(target_arch = "aarch64", target_os = "linux")) {
        Platform::Aarch64Linux
    } else if cfg!(windows) {
        Platform::Win64
    } else {
        Platform::Linux64
    };

    /// Its row of the platform table.
    pub fn spec(self) -> &'static PlatformSpec {
        &SPECS[self as usize]
    }

    /// The name `--platforms` takes (`linux64`, `win64`, `aarch64-linux`).
    pub fn name(self) -> &'static str {
        self.spec().name
    }

    /// The folder under `binaries/` in an archive of FMI `version`; `None` when that
    /// version names no folder for the platform (aarch64 in FMI 2.0).
    pub fn folder_for(self, version: FmiVersion) -> Option<&'static str> {
        match version {
            FmiVersion::V2 => self.spec().fmi2_folder,
            FmiVersion::V3 => Some(self.spec().fmi3_folder),
        }
    }

    /// The folder a host on this platform loads FMI `version` binaries from: the archive's
    /// folder where the version names one, else the FMI 3.0 tuple (an FMI 2.0 host on
    /// aarch64-linux looks under `binaries/aarch64-linux/`, never under `linux64/`, which
    /// holds x86-64 binaries).
    pub fn host_folder(self, version: FmiVersion) -> &'static str {
        self.folder_for(version).unwrap_or(self.spec().fmi3_folder)
    }

    /// The platform whose folder in FMI `version` archives is `folder`.
    pub fn by_folder(folder: &str, version: FmiVersion) -> Option<Platform> {
        Platform::ALL.into_iter().find(|p| p.folder_for(version) == Some(folder))
    }

    /// The shared library's extension on that platform.
    pub fn extension(self) -> &'static str {
        self.spec().extension
    }

    /// The names `--platforms` takes, comma-separated (for messages).
    pub fn names() -> String {
        Platform::ALL.map(Platform::name).join(", ")
    }

    /// Parses a comma-separated list such as `linux64,win64,aarch64-linux` (sorted, without
    /// duplicates).
    pub fn parse_list(text: &str) -> Result<Vec<Platform>, String> {
        let mut out = Vec::new();
        for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let p = Platform::ALL.into_iter().find(|p| p.name() == item).ok_or_else(|| {
                format!("unknown platform {item:?}; expected a comma-separated list of {}", Platform::names())
            })?;
            if !out.contains(&p) {
                out.push(p);
            }
        }
        if out.is_empty() {
            return Err(format!(
                "no platform given; expected a comma-separated list of {}",
                Platform::names()
            ));
        }
        out.sort();
        Ok(out)
    }

    /// Checks that `bytes` look like a shared library of this platform (an ELF shared object
    /// or a PE DLL of its machine) built from this crate's model descriptions (every model's
    /// GUID is in it), so an unrelated or stale file is refused by name.
    pub fn check_library(self, bytes: &[u8], path: &Path) -> Result<(), String> {
        let u16_at = |i: usize| bytes.get(i..i + 2).map(|b| u16::from_le_bytes([b[0], b[1]]));
        let u32_at = |i: usize| bytes.get(i..i + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        let spec = self.spec();
        let ok = match spec.format {
            // ELF, 64-bit, little-endian, shared object (ET_DYN), the machine.
            BinaryFormat::Elf { machine } => {
                bytes.starts_with(b"\x7fELF\x02\x01") && u16_at(16) == Some(3) && u16_at(18) == Some(machine)
            }
            // MZ header, PE signature, the machine, characteristics IMAGE_FILE_DLL.
            BinaryFormat::PeDll { machine } => {
                let pe = u32_at(0x3c).map(|o| o as usize);
                bytes.starts_with(b"MZ")
                    && pe.is_some_and(|o| bytes.get(o..o + 4) == Some(b"PE\0\0".as_slice()))
                    && pe.and_then(|o| u16_at(o + 4)) == Some(machine)
                    && pe.and_then(|o| u16_at(o + 22)).is_some_and(|c| c & 0x2000 != 0)
            }
        };
        if !ok {
            let article = if spec.name.starts_with(['a', 'e', 'i', 'o', 'u']) { "an" } else { "a" };
            return Err(format!(
                "{} is not {article} {} shared library (expected {})",
                path.display(),
                spec.name,
                spec.format_name
            ));
        }
        for model in ModelMeta::all() {
            if !bytes.windows(model.guid.len()).any(|w| w == model.guid.as_bytes()) {
                return Err(format!(
                    "{} was built from other model descriptions (it lacks the GUID {} of {}); rebuild it \
                     with: {}",
                    path.display(),
                    model.guid,
                    model.model_identifier,
                    spec.build
                ));
            }
        }
        Ok(())
    }

    /// Finds the library cargo cross-compiled for this platform's target,
    /// `target/<cross_target>/release/<library_file>`, in the target folder of the running
    /// executable (`target/release/wafer-fmu`, or a test or example under it). The native
    /// platform's library is [`find_library`]'s.
    pub fn find_cross_library(self) -> Result<PathBuf, String> {
        let exe =
            std::env::current_exe().map_err(|e| format!("cannot locate the running executable: {e}"))?;
        self.find_cross_library_from(&exe)
    }

    /// [`Platform::find_cross_library`] for the executable `exe`.
    pub fn find_cross_library_from(self, exe: &Path) -> Result<PathBuf, String> {
        let spec = self.spec();
        let Some(target) = spec.cross_target else {
            return find_library();
        };
        let under = |dir: &Path| dir.join(target).join("release").join(spec.library_file);
        let mut tried = Vec::new();
        for dir in exe.ancestors().skip(1).take(4) {
            let p = under(dir);
            if p.is_file() {
                return Ok(p);
            }
            tried.push(p);
        }
        // Name the one under a folder called `target` (cargo's), else the one beside `release/`.
        let expected = exe
            .ancestors()
            .find(|d| d.file_name().is_some_and(|n| n == "target"))
            .map(under)
            .or_else(|| tried.get(1).cloned())
            .map(|p| p.display().to_string())
            .unwrap_or_default();
        Err(format!(
            "the {} binaries need the library {expected}, which does not exist; build it with: {}; \
             or pass {} PATH",
            spec.name, spec.build, spec.library_option
        ))
    }
}

/// An FMI version and the platforms its archives carry binaries for, each with its folder.
pub type VersionBinaries = (FmiVersion, Vec<(Platform, &'static str)>);

/// The binaries of each exported version (the platforms and their folders), and a notice
/// for each platform a version cannot carry: FMI 2.0 names no folder for aarch64-linux, so
/// its binary goes into the FMI 3.0 archives only. Refused (before anything is written)
/// when such a platform is asked for and no FMI 3.0 archive is exported, or when the FMI 2.0
/// archives would be left with no binary at all.
pub fn binary_folders(
    platforms: &[Platform],
    versions: &[FmiVersion],
) -> Result<(Vec<VersionBinaries>, Vec<String>), String> {
    let mut out = Vec::new();
    let mut notices = Vec::new();
    for &version in versions {
        let folders: Vec<(Platform, &'static str)> =
            platforms.iter().filter_map(|&p| p.folder_for(version).map(|f| (p, f))).collect();
        let without: Vec<&str> =
            platforms.iter().filter(|p| p.folder_for(version).is_none()).map(|p| p.name()).collect();
        if !without.is_empty() {
            let names = without.join(", ");
            let why = format!(
                "FMI {} names no binaries folder for {names} (its platforms are linux32, linux64, win32, \
                 win64 and darwin64); as the Modelica Reference-FMUs do, aarch64-linux binaries go into \
                 FMI 3.0 archives only (binaries/aarch64-linux/)",
                version.text()
            );
            if !versions.contains(&FmiVersion::V3) {
                return Err(format!(
                    "--platforms {names}: {why}; export FMI 3.0 archives with --fmi-version 3 (or 2,3)"
                ));
            }
            if folders.is_empty() {
                return Err(format!(
                    "--platforms {names}: the FMI {} archives would have no binary: {why}; add linux64 or \
                     win64 to --platforms, or export FMI 3.0 alone (--fmi-version 3)",
                    version.text()
                ));
            }
            notices.push(format!("the FMI {} archives carry no {names} binary: {why}", version.text()));
        }
        out.push((version, folders));
    }
    Ok((out, notices))
}

/// What to export besides the per-model archives.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ExportOptions {
    /// The shared library of each platform to package, in archive order.
    pub libraries: Vec<(Platform, PathBuf)>,
    /// Also write [`ssp::SSP_FILE`] with the three loop FMUs.
    pub ssp: bool,
    /// The user's plant in the SSP package in place of WaferStagePlant, with its mapping.
    pub ssp_plant: Option<(PathBuf, PlantMap)>,
    /// Folder of tuned presets (`<controller>.toml`): when it holds the preset of the
    /// exported controller's algorithm, the SSP package gets the tuned variants too.
    pub presets: Option<PathBuf>,
    /// FMI versions to export (empty: 2.0). One version writes into the output folder,
    /// both into its sub-folders `fmi2/` and `fmi3/`.
    pub versions: Vec<FmiVersion>,
    /// FMI 3.0 descriptions without the models' clocks ([`without_clocks`]), for importers
    /// that enter Event Mode but drive no clocks.
    pub no_clocks: bool,
}

/// `model` described without its clocks (`export --no-clocks`): no `<Clock>`, the clocked
/// variables with their declared variability and no `clocks`, no Event Mode and no
/// Scheduled Execution, so an importer instantiates it without Event Mode and the model
/// samples inside fmi3DoStep. The binary and the instantiation token are the same. Built
/// once per model and kept for the process.
pub fn without_clocks(model: &'static ModelMeta) -> &'static ModelMeta {
    use wafer_fmu::description::{Known, VarMeta};
    static BUILT: std::sync::Mutex<Vec<&'static ModelMeta>> = std::sync::Mutex::new(Vec::new());
    if model.clocks.is_empty() {
        return model;
    }
    let mut built = BUILT.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(m) = built.iter().find(|m| m.model_identifier == model.model_identifier) {
        return m;
    }
    let variables: Vec<VarMeta> = model
        .variables
        .iter()
        .map(|v| {
            let dependencies: Vec<_> =
                v.dependencies.iter().copied().filter(|(k, _)| !matches!(k, Known::Clock(_))).collect();
            VarMeta { clocks: &[], dependencies: Box::leak(dependencies.into_boxed_slice()), ..v.clone() }
        })
        .collect();
    let m: &'static ModelMeta = Box::leak(Box::new(ModelMeta {
        clocks: &[],
        variables: Box::leak(variables.into_boxed_slice()),
        ..model.clone()
    }));
    built.push(m);
    m
}

impl ExportOptions {
    /// The versions to export, sorted (2.0 when none was given).
    pub fn versions(&self) -> Vec<FmiVersion> {
        let mut v = if self.versions.is_empty() { vec![FmiVersion::V2] } else { self.versions.clone() };
        v.sort();
        v.dedup();
        v
    }
}

/// The folder the archives of `version` go to when `versions` are exported into `out`.
pub fn version_dir(out: &Path, versions: &[FmiVersion], version: FmiVersion) -> PathBuf {
    if versions.len() > 1 {
        out.join(version.prefix())
    } else {
        out.to_path_buf()
    }
}

/// The parameter sets and SSD variants of the package: the controller's gains (the
/// paper's, the tuned preset's when given) x, with this project's plant, Case 1 and Case 2.
fn ssp_parameters(
    cfg: &Config,
    tuned: Option<Vec<(String, Start)>>,
    our_plant: bool,
) -> Result<(Vec<ssp::ParameterSet>, Vec<ssp::Variant>), String> {
    let controller = ModelMeta::by_identifier("WaferStageController").ok_or("no controller model")?;
    let overrides = cfg.of("WaferStageController");
    let algorithm = match overrides.get("algorithm") {
        Some(Start::Integer(a)) => *a,
        _ => match controller.by_name("algorithm").and_then(|v| v.start) {
            Some(Start::Integer(a)) => a,
            _ => 4,
        },
    };
    let name = crate::experiment::CONTROLLERS
        .iter()
        .find(|(_, a)| *a == algorithm)
        .map(|(n, _)| *n)
        .ok_or_else(|| format!("algorithm {algorithm} is none of the four"))?;
    let paper: Vec<(String, Start)> = crate::experiment::tune::tuned_gains(name)?
        .iter()
        .map(|(g, _, _)| {
            let v = overrides.get(*g).copied().or_else(|| controller.by_name(g).and_then(|v| v.start));
            v.map(|v| (g.to_string(), v)).ok_or_else(|| format!("the controller has no start value for {g}"))
        })
        .collect::<Result<_, String>>()?;
    let mut sets = vec![ssp::ParameterSet {
        element: "controller",
        file: "parameters/controller_paper.ssv".into(),
        name: format!("{name} gains as exported (the paper's unless configured)"),
        values: paper,
    }];
    if let Some(values) = tuned {
        sets.push(ssp::ParameterSet {
            element: "controller",
            file: "parameters/controller_tuned.ssv".into(),
            name: format!("{name} tuned gains"),
            values,
        });
    }
    let has_tuned = sets.len() == 2;
    let mut variants = Vec::new();
    if our_plant {
        for (case, a_d) in [(1, 0.0), (2, 0.03)] {
            sets.push(ssp::ParameterSet {
                element: "plant",
                file: format!("parameters/plant_case{case}.ssv"),
                name: format!("Case {case}: disturbance amplitude {a_d} m/s^2 at 1 Hz"),
                values: vec![
                    ("disturbance_amplitude".into(), Start::Real(a_d)),
                    ("disturbance_frequency".into(), Start::Real(1.0)),
                ],
            });
        }
        let (case1, case2) = (sets.len() - 2, sets.len() - 1);
        for (gains, label) in [(0, "paper"), (1, "tuned")] {
            if gains == 1 && !has_tuned {
                continue;
            }
            for (case, set) in [(1, case1), (2, case2)] {
                let file = if gains == 0 && case == 1 {
                    "SystemStructure.ssd".to_string()
                } else {
                    format!("Case{case}_{label}.ssd")
                };
                variants.push(ssp::Variant {
                    file,
                    description: format!("Case {case}, the {label} gains of {name}."),
                    sets: vec![gains, set],
                });
            }
        }
    } else {
        variants.push(ssp::Variant {
            file: "SystemStructure.ssd".into(),
            description: format!("The paper's gains of {name}."),
            sets: vec![0],
        });
        if has_tuned {
            variants.push(ssp::Variant {
                file: "Tuned.ssd".into(),
                description: format!("The tuned gains of {name}."),
                sets: vec![1],
            });
        }
    }
    Ok((sets, variants))
}

/// The tuned gains of the exported controller's algorithm from `dir`, if its preset is there.
fn tuned_preset(cfg: &Config, dir: &Path) -> Result<Option<Vec<(String, Start)>>, String> {
    let overrides = cfg.of("WaferStageController");
    let algorithm = match overrides.get("algorithm") {
        Some(Start::Integer(a)) => *a,
        _ => 4,
    };
    let Some((name, _)) = crate::experiment::CONTROLLERS.iter().find(|(_, a)| *a == algorithm) else {
        return Ok(None);
    };
    let path = dir.join(format!("{name}.toml"));
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let preset = Config::parse(&text, &path.display().to_string())?;
    let gains = crate::experiment::tune::tuned_gains(name)?;
    Ok(Some(
        preset
            .of("WaferStageController")
            .into_iter()
            .filter(|(k, _)| gains.iter().any(|(g, _, _)| g == k))
            .collect(),
    ))
}

/// The default experiment of the exported descriptions: the scan's duration, 1 ms steps.
pub fn default_experiment(cfg: &Config) -> Result<DefaultExperiment, String> {
    // Rounded to 1 ns so that the XML shows 6.796, not 6.795999999999999.
    let duration = (trajectory_of(cfg)?.duration() * 1e9).round() / 1e9;
    Ok(DefaultExperiment { start_time: 0.0, stop_time: duration, step_size: 1e-3 })
}

/// Writes one FMI 2.0 archive per model into `out`, with the linux64 `library`, and
/// returns their paths.
pub fn export(cfg: &Config, library: &Path, out: &Path) -> Result<Vec<PathBuf>, String> {
    let opts =
        ExportOptions { libraries: vec![(Platform::Linux64, library.to_path_buf())], ..Default::default() };
    export_with(cfg, &opts, out).map(|(paths, _)| paths)
}

/// What model `id` notes about the start values `overrides` (its registry check's
/// warnings), for its documentation page.
fn model_notices(
    id: &str,
    overrides: &std::collections::BTreeMap<String, Start>,
) -> Result<Vec<String>, String> {
    let r = wafer_fmu::fmi2::registry::by_identifier(id).ok_or_else(|| format!("{id} is not registered"))?;
    let values: Vec<(String, Start)> = overrides.iter().map(|(k, v)| (k.clone(), *v)).collect();
    (r.check)(&values).map_err(|e| format!("{id}: {e}"))
}

/// Writes one archive per model into `out` (and the SSP package when asked for) and
/// returns their paths and the warnings. Everything is built in memory and checked first
/// (the user's plant and its mapping included), so a failure writes no file; each file is
/// then written atomically.
pub fn export_with(
    cfg: &Config,
    opts: &ExportOptions,
    out: &Path,
) -> Result<(Vec<PathBuf>, Vec<String>), String> {
    if opts.ssp_plant.is_some() && !opts.ssp {
        return Err("--plant and --map on export apply to the SSP package: add --ssp".into());
    }
    if opts.libraries.is_empty() {
        return Err("no platform to export a binary for".into());
    }
    let versions = opts.versions();
    if opts.ssp && !versions.contains(&FmiVersion::V2) {
        return Err(
            "--ssp packages the FMI 2.0 archives: add 2 to --fmi-version (e.g. --fmi-version 2,3)".into()
        );
    }
    let platforms: Vec<Platform> = opts.libraries.iter().map(|(p, _)| *p).collect();
    let (folders, mut warnings) = binary_folders(&platforms, &versions)?;
    let mut libraries = Vec::new();
    for (platform, path) in &opts.libraries {
        let bytes = std::fs::read(path)
            .map_err(|e| format!("cannot read the {} library {}: {e}", platform.name(), path.display()))?;
        platform.check_library(&bytes, path)?;
        libraries.push((*platform, bytes));
    }
    let experiment = default_experiment(cfg)?;
    let mut archives = Vec::new();
    let mut built: Vec<(&str, Vec<u8>)> = Vec::new();
    for (version, folders) in folders {
        let dir = version_dir(out, &versions, version);
        let binaries: Vec<Binary> = folders
            .iter()
            .filter_map(|&(p, folder)| {
                let (_, bytes) = libraries.iter().find(|(l, _)| *l == p)?;
                Some(Binary { platform: folder, extension: p.extension(), bytes: bytes.clone() })
            })
            .collect();
        for model in ModelMeta::all() {
            let model =
                if opts.no_clocks && version == FmiVersion::V3 { without_clocks(model) } else { model };
            let overrides = cfg.of(model.model_identifier);
            let notices = model_notices(model.model_identifier, &overrides)?;
            let doc = html::render_for(model, &overrides, Some(experiment), version, &notices);
            let spec = ArchiveSpec {
                model,
                version,
                overrides,
                experiment: Some(experiment),
                binaries: &binaries,
                extra: vec![(html::DOCUMENTATION_FILE.to_string(), doc.into_bytes())],
            };
            let bytes = build(&spec)?;
            if version == FmiVersion::V2 {
                built.push((model.model_identifier, bytes.clone()));
            }
            archives.push((archive_path(&dir, model), bytes));
        }
    }
    let ssp_dir = version_dir(out, &versions, FmiVersion::V2);
    if opts.ssp {
        let component =
            |element: &'static str, name: &str, bytes: Vec<u8>| -> Result<ssp::Component, String> {
                let (description, _) = Description::read_archive_bytes(&bytes, Path::new(name))?;
                Ok(ssp::Component { element, archive_name: name.to_string(), description, bytes })
            };
        let ours = |id: &str| -> Result<Vec<u8>, String> {
            built.iter().find(|(m, _)| *m == id).map(|(_, b)| b.clone()).ok_or(format!("{id} was not built"))
        };
        let mut components = vec![
            component("trajectory", "ScanTrajectory.fmu", ours("ScanTrajectory")?)?,
            component("controller", "WaferStageController.fmu", ours("WaferStageController")?)?,
        ];
        let map = match &opts.ssp_plant {
            None => {
                components.push(component("plant", "WaferStagePlant.fmu", ours("WaferStagePlant")?)?);
                PlantMap::ours()
            }
            Some((path, map)) => {
                let d = ssp_plant(path, map)?;
                let bytes =
                    std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
                let file = path
                    .file_name()
                    .map(|f| f.to_string_lossy().into_owned())
                    .ok_or_else(|| format!("--plant {}: not a file name", path.display()))?;
                if ["ScanTrajectory.fmu", "WaferStageController.fmu"].contains(&file.as_str()) {
                    return Err(format!(
                        "--plant {}: the file name {file} is taken by the loop's own FMUs",
                        path.display()
                    ));
                }
                components.push(ssp::Component {
                    element: "plant",
                    archive_name: file,
                    description: d,
                    bytes,
                });
                map.clone()
            }
        };
        let tuned = match &opts.presets {
            Some(dir) => tuned_preset(cfg, dir)?,
            None => None,
        };
        let (sets, variants) = ssp_parameters(cfg, tuned, opts.ssp_plant.is_none())?;
        let package = ssp::Package { components, map, experiment, sets, variants };
        let (bytes, w) = package.build()?;
        warnings.extend(w);
        archives.push((ssp_dir.join(ssp::SSP_FILE), bytes));
    }
    for &version in &versions {
        let dir = version_dir(out, &versions, version);
        std::fs::create_dir_all(&dir)
            .map_err(|e| format!("cannot create the output folder {}: {e}", dir.display()))?;
    }
    for (path, bytes) in &archives {
        write_atomically(path, bytes)?;
    }
    Ok((archives.into_iter().map(|(p, _)| p).collect(), warnings))
}

/// Checks a `--plant` for the SSP package: an SSP 1.0 master runs FMI 2.0 Co-Simulation
/// FMUs only (Model Exchange needs an integrator in the master, FMI 3.0 is not SSP 1.0's).
fn ssp_plant(path: &Path, map: &PlantMap) -> Result<Description, String> {
    let (d, _) = Description::read_archive(path)?;
    if d.fmi_version != "2.0" || d.co_simulation.is_none() {
        let version = if d.is_fmi3() { "3.0".to_string() } else { d.fmi_version.clone() };
        return Err(format!(
            "--plant {}: {} is FMI {version} {}; export --ssp takes an FMI 2.0 Co-Simulation plant \
             (what an SSP 1.0 master runs); simulate --plant and tune --plant run FMI 2.0 and 3.0 \
             Co-Simulation and Model Exchange plants",
            path.display(),
            d.model_name,
            d.interfaces()
        ));
    }
    LoopFmus::check_plant_as(path, map, Some(crate::import::description::Interface::CoSimulation))
        .map(|(d, _)| d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_platform_table_names_each_folder_once_and_in_order() {
        for (i, p) in Platform::ALL.into_iter().enumerate() {
            assert_eq!(p as usize, i, "{p:?} is not at its index of SPECS");
            assert_eq!(Platform::parse_list(p.name()).unwrap(), [p]);
            for version in FmiVersion::ALL {
                if let Some(folder) = p.folder_for(version) {
                    assert_eq!(Platform::by_folder(folder, version), Some(p), "{folder}");
                }
            }
            // The FMI 3.0 tuple is <arch>-<os>; a cross-built platform names its target.
            let (arch, os) = p.spec().fmi3_folder.split_once('-').unwrap();
            if let Some(target) = p.spec().cross_target {
                assert!(target.starts_with(arch) && target.contains(os), "{target} vs {arch}-{os}");
                assert!(p.spec().build.contains(&format!("--target {target}")), "{}", p.spec().build);
            }
        }
        let spec = Platform::Aarch64Linux.spec();
        assert_eq!((spec.fmi2_folder, spec.fmi3_folder, spec.extension), (None, "aarch64-linux", "so"));
        assert_eq!((spec.cross_target, spec.library_file), (Some(AARCH64_TARGET), "libwafer_fmu.so"));
        assert_eq!(spec.library_option, "--aarch64-library");
        assert_eq!(spec.format, BinaryFormat::Elf { machine: 183 });
    }

    #[test]
    fn the_host_platform_follows_the_build() {
        let expected = if cfg!(all(target_arch = "aarch64", target_os = "linux")) {
            Platform::Aarch64Linux
        } else if cfg!(windows) {
            Platform::Win64
        } else {
            Platform::Linux64
        };
        assert_eq!(Platform::HOST, expected);
        #[cfg(all(target_arch = "x86_64", target_os = "linux"))]
        assert_eq!(
            (Platform::HOST.host_folder(FmiVersion::V2), Platform::HOST.host_folder(FmiVersion::V3)),
            ("linux64", "x86_64-linux")
        );
        // An FMI 2.0 host on aarch64-linux looks under the FMI 3.0 tuple, not linux64.
        assert_eq!(Platform::Aarch64Linux.host_folder(FmiVersion::V2), "aarch64-linux");
        assert_eq!(Platform::Aarch64Linux.host_folder(FmiVersion::V3), "aarch64-linux");
    }

    #[test]
    fn platform_lists_name_every_platform_when_refused() {
        assert_eq!(
            Platform::parse_list("aarch64-linux, linux64,aarch64-linux").unwrap(),
            [Platform::Linux64, Platform::Aarch64Linux]
        );
        let e = Platform::parse_list("linux64,arm64").unwrap_err();
        assert!(
            e.contains("unknown platform \"arm64\"") && e.contains("linux64, win64, aarch64-linux"),
            "{e}"
        );
        assert!(Platform::parse_list(" , ").unwrap_err().contains("linux64, win64, aarch64-linux"));
    }

    #[test]
    fn aarch64_goes_into_fmi3_archives_only() {
        use FmiVersion::{V2, V3};
        let all = Platform::ALL;
        let (folders, notices) = binary_folders(&all, &[V2, V3]).unwrap();
        assert_eq!(
            folders,
            [
                (V2, vec![(Platform::Linux64, "linux64"), (Platform::Win64, "win64")]),
                (
                    V3,
                    vec![
                        (Platform::Linux64, "x86_64-linux"),
                        (Platform::Win64, "x86_64-windows"),
                        (Platform::Aarch64Linux, "aarch64-linux")
                    ]
                ),
            ]
        );
        assert_eq!(notices.len(), 1);
        assert!(notices[0].contains("the FMI 2.0 archives carry no aarch64-linux binary"), "{}", notices[0]);
        let (_, notices) = binary_folders(&all, &[V3]).unwrap();
        assert!(notices.is_empty(), "{notices:?}");
        let e = binary_folders(&all, &[V2]).unwrap_err();
        assert!(
            e.contains("FMI 2.0 names no binaries folder for aarch64-linux") && e.contains("--fmi-version 3"),
            "{e}"
        );
        let e = binary_folders(&[Platform::Aarch64Linux], &[V2, V3]).unwrap_err();
        assert!(e.contains("the FMI 2.0 archives would have no binary"), "{e}");
        let (_, notices) = binary_folders(&[Platform::Linux64, Platform::Win64], &[V2]).unwrap();
        assert!(notices.is_empty());
    }

    #[test]
    fn a_missing_cross_library_names_the_expected_file_the_build_and_the_option() {
        let tmp = tempfile::tempdir().unwrap();
        let exe = tmp.path().join("target").join("release").join("wafer-fmu");
        let e = Platform::Aarch64Linux.find_cross_library_from(&exe).unwrap_err();
        let expected = tmp.path().join("target").join(AARCH64_TARGET).join("release").join("libwafer_fmu.so");
        assert!(e.contains(&format!("{}, which does not exist", expected.display())), "{e}");
        assert!(e.contains("apt-get install gcc-aarch64-linux-gnu libc6-dev-arm64-cross"), "{e}");
        assert!(
            e.contains("cargo build --release -p wafer-fmu --lib --target aarch64-unknown-linux-gnu"),
            "{e}"
        );
        assert!(e.contains("or pass --aarch64-library PATH"), "{e}");
        // Where cargo put it, it is found.
        std::fs::create_dir_all(expected.parent().unwrap()).unwrap();
        std::fs::write(&expected, b"").unwrap();
        assert_eq!(Platform::Aarch64Linux.find_cross_library_from(&exe).unwrap(), expected);
        let e = Platform::Win64.find_cross_library_from(&exe).unwrap_err();
        assert!(e.contains("x86_64-pc-windows-gnu") && e.contains("--win64-library PATH"), "{e}");
    }

    /// A 64-bit little-endian ELF header of type `e_type` and machine `machine`.
    fn elf(e_type: u16, machine: u16) -> Vec<u8> {
        let mut b = vec![0u8; 64];
        b[..6].copy_from_slice(b"\x7fELF\x02\x01");
        b[16..18].copy_from_slice(&e_type.to_le_bytes());
        b[18..20].copy_from_slice(&machine.to_le_bytes());
        b
    }

    #[test]
    fn an_aarch64_library_is_checked_on_its_elf_header_and_guids() {
        let path = Path::new("lib.so");
        let with_guids = |mut b: Vec<u8>| {
            for m in ModelMeta::all() {
                b.extend_from_slice(m.guid.as_bytes());
            }
            b
        };
        let a64 = with_guids(elf(3, 183));
        Platform::Aarch64Linux.check_library(&a64, path).unwrap();
        let e = Platform::Linux64.check_library(&a64, path).unwrap_err();
        assert!(e.contains("is not a linux64 shared library (expected an x86-64 ELF shared object)"), "{e}");
        for bad in [with_guids(elf(3, 62)), with_guids(elf(2, 183)), b"not a library".to_vec()] {
            let e = Platform::Aarch64Linux.check_library(&bad, path).unwrap_err();
            assert!(
                e.contains(
                    "lib.so is not an aarch64-linux shared library (expected an AArch64 ELF shared object)"
                ),
                "{e}"
            );
        }
        let e = Platform::Aarch64Linux.check_library(&elf(3, 183), path).unwrap_err();
        assert!(
            e.contains("was built from other model descriptions")
                && e.contains("--target aarch64-unknown-linux-gnu"),
            "{e}"
        );
    }
}
