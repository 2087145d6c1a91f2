//! The exporter: a checked configuration in, one `.fmu` archive per model and FMI version
//! out, each with its `documentation/index.html`, the binaries of the requested platforms
//! (linux64, and win64 when the cross-compiled DLL is there; `x86_64-linux` and
//! `x86_64-windows` in FMI 3.0 archives) and, on request, the SSP package of the closed
//! loop (`WaferStageLoop.ssp`, of the FMI 2.0 archives). One binary serves both versions.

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

/// An FMI 2.0 platform the exporter packages a binary for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Platform {
    Linux64,
    Win64,
}

/// The Rust target whose `cdylib` becomes `binaries/win64/<id>.dll`.
pub const WINDOWS_TARGET: &str = "x86_64-pc-windows-gnu";

/// File name of the crate's library as cargo builds it for [`WINDOWS_TARGET`].
pub const WINDOWS_LIBRARY_FILE: &str = "wafer_fmu.dll";

/// How to build the Windows library on a Debian machine.
pub const WINDOWS_BUILD: &str =
    "rustup target add x86_64-pc-windows-gnu && apt-get install gcc-mingw-w64-x86-64 \
     && cargo build --release -p wafer-fmu --lib --target x86_64-pc-windows-gnu (the linker is set in .cargo/config.toml)";

impl Platform {
    /// Every platform, in archive order.
    pub const ALL: [Platform; 2] = [Platform::Linux64, Platform::Win64];

    /// The folder under `binaries/` of an FMI 2.0 archive (the name `--platforms` takes).
    pub fn folder(self) -> &'static str {
        match self {
            Platform::Linux64 => "linux64",
            Platform::Win64 => "win64",
        }
    }

    /// The folder under `binaries/` in an archive of FMI `version` (FMI 3.0 names
    /// platforms by `<arch>-<os>` tuples).
    pub fn folder_for(self, version: FmiVersion) -> &'static str {
        match (self, version) {
            (p, FmiVersion::V2) => p.folder(),
            (Platform::Linux64, FmiVersion::V3) => "x86_64-linux",
            (Platform::Win64, FmiVersion::V3) => "x86_64-windows",
        }
    }

    /// The shared library's extension on that platform.
    pub fn extension(self) -> &'static str {
        match self {
            Platform::Linux64 => "so",
            Platform::Win64 => "dll",
        }
    }

    /// Parses a comma-separated list such as `linux64,win64` (sorted, without duplicates).
    pub fn parse_list(text: &str) -> Result<Vec<Platform>, String> {
        let mut out = Vec::new();
        for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let p = Platform::ALL.into_iter().find(|p| p.folder() == item).ok_or_else(|| {
                format!("unknown platform {item:?}; expected a comma-separated list of linux64, win64")
            })?;
            if !out.contains(&p) {
                out.push(p);
            }
        }
        if out.is_empty() {
            return Err("no platform given; expected a comma-separated list of linux64, win64".into());
        }
        out.sort();
        Ok(out)
    }

    /// Checks that `bytes` look like a 64-bit x86 shared library of this platform (ELF
    /// or PE DLL) built from this crate's model descriptions (every model's GUID is in it),
    /// so an unrelated or stale file is refused by name.
    pub fn check_library(self, bytes: &[u8], path: &Path) -> Result<(), String> {
        let u16_at = |i: usize| bytes.get(i..i + 2).map(|b| u16::from_le_bytes([b[0], b[1]]));
        let u32_at = |i: usize| bytes.get(i..i + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        let ok = match self {
            // ELF, 64-bit, little-endian, shared object, x86-64.
            Platform::Linux64 => {
                bytes.starts_with(b"\x7fELF\x02\x01") && u16_at(16) == Some(3) && u16_at(18) == Some(62)
            }
            // MZ header, PE signature, machine AMD64, characteristics IMAGE_FILE_DLL.
            Platform::Win64 => {
                let pe = u32_at(0x3c).map(|o| o as usize);
                bytes.starts_with(b"MZ")
                    && pe.is_some_and(|o| bytes.get(o..o + 4) == Some(b"PE\0\0".as_slice()))
                    && pe.and_then(|o| u16_at(o + 4)) == Some(0x8664)
                    && pe.and_then(|o| u16_at(o + 22)).is_some_and(|c| c & 0x2000 != 0)
            }
        };
        if !ok {
            return Err(format!(
                "{} is not a {} shared library (expected {})",
                path.display(),
                self.folder(),
                match self {
                    Platform::Linux64 => "an x86-64 ELF shared object",
                    Platform::Win64 => "an x86-64 PE DLL",
                }
            ));
        }
        for model in ModelMeta::all() {
            if !bytes.windows(model.guid.len()).any(|w| w == model.guid.as_bytes()) {
                return Err(format!(
                    "{} was built from other model descriptions (it lacks the GUID {} of {}); rebuild it{}",
                    path.display(),
                    model.guid,
                    model.model_identifier,
                    match self {
                        Platform::Linux64 => " with `cargo build --release`".to_string(),
                        Platform::Win64 => format!(": {WINDOWS_BUILD}"),
                    }
                ));
            }
        }
        Ok(())
    }
}

/// Finds the Windows library cargo cross-compiled for [`WINDOWS_TARGET`]:
/// `target/x86_64-pc-windows-gnu/release/wafer_fmu.dll` in the target folder of the
/// running executable (`target/release/wafer-fmu`, or a test or example under it).
pub fn find_windows_library() -> Result<PathBuf, String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot locate the running executable: {e}"))?;
    let mut tried = Vec::new();
    for dir in exe.ancestors().skip(1).take(4) {
        let p = dir.join(WINDOWS_TARGET).join("release").join(WINDOWS_LIBRARY_FILE);
        if p.is_file() {
            return Ok(p);
        }
        tried.push(p);
    }
    // Name the one under a folder called `target` (cargo's), else the one beside `release/`.
    let expected = exe
        .ancestors()
        .find(|d| d.file_name().is_some_and(|n| n == "target"))
        .map(|t| t.join(WINDOWS_TARGET).join("release").join(WINDOWS_LIBRARY_FILE))
        .or_else(|| tried.get(1).cloned())
        .map(|p| p.display().to_string())
        .unwrap_or_default();
    Err(format!(
        "binaries/win64 needs the Windows library {expected}, which does not exist; build it with: \
         {WINDOWS_BUILD}; or pass --win64-library PATH"
    ))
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
    let mut libraries = Vec::new();
    for (platform, path) in &opts.libraries {
        let bytes = std::fs::read(path)
            .map_err(|e| format!("cannot read the {} library {}: {e}", platform.folder(), path.display()))?;
        platform.check_library(&bytes, path)?;
        libraries.push((*platform, bytes));
    }
    let experiment = default_experiment(cfg)?;
    let mut archives = Vec::new();
    let mut built: Vec<(&str, Vec<u8>)> = Vec::new();
    for &version in &versions {
        let dir = version_dir(out, &versions, version);
        let binaries: Vec<Binary> = libraries
            .iter()
            .map(|(p, bytes)| Binary {
                platform: p.folder_for(version),
                extension: p.extension(),
                bytes: bytes.clone(),
            })
            .collect();
        for model in ModelMeta::all() {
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
    let mut warnings = Vec::new();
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
