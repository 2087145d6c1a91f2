//! `wafer_fmu._native`: the native master of `wafer-fmu simulate` in the Python process,
//! and the exporter of `wafer-fmu export` with the FMU library's binary inside this
//! extension. The Python package (`python/wafer_fmu`) wraps both with checks, numpy
//! arrays and docstrings.
//!
//! `simulate` takes the CLI's own settings (`--set MODEL.NAME=VALUE`, `--map`,
//! `--plant-set`, `--plant-interface`, `--plant-rtol`, `--plant-atol`), opens the loop as
//! the command does (`master::request`) and runs the same code (`master::simulate_observed`),
//! so the traces are the command's, bit for bit. `Loop` keeps the opened archives for any
//! number of such runs (a study's worker, a test suite). The loop runs with the GIL released;
//! every `check_every` communication points it takes the GIL back to look for Ctrl-C
//! (`KeyboardInterrupt`) and to call the progress callback.

use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use std::path::PathBuf;
use wafer_fmu::description::FmiVersion;
use wafer_fmu_tools::experiment::metrics::{self, MetricSettings, Metrics};
use wafer_fmu_tools::export::config::Config;
use wafer_fmu_tools::export::trajectory_of;
use wafer_fmu_tools::export::{export_with, ExportOptions, Platform};
use wafer_fmu_tools::import::description::Interface;
use wafer_fmu_tools::import::host::HostError;
use wafer_fmu_tools::master::request::{plant_values, settings, PlantRequest};
use wafer_fmu_tools::master::{simulate_observed, LoopFmus, LoopSetup, Trace};

create_exception!(
    _native,
    WaferFmuError,
    PyRuntimeError,
    "An FMU of the loop failed: its message (what it logged) and the time [s] of the failure."
);

/// The FMU library's shared library, built with this extension (build.rs).
static LIBRARY: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/libwafer_fmu.so"));

/// What ended a run: a setting refused before the loop started (`ValueError`), an FMU's
/// failure (`WaferFmuError`), or Ctrl-C / the progress callback (its Python exception).
enum Failure {
    Setting(String),
    Fmu(String),
    Python(PyErr),
}

impl From<Failure> for PyErr {
    /// `ValueError` for a setting, `WaferFmuError` for an FMU's failure, or the Python
    /// exception itself.
    fn from(f: Failure) -> PyErr {
        match f {
            Failure::Setting(m) => PyValueError::new_err(m),
            Failure::Fmu(m) => WaferFmuError::new_err(m),
            Failure::Python(e) => e,
        }
    }
}

/// One run of the loaded loop with the settings `set` (`MODEL.NAME=VALUE`) and the plant's
/// start values `plant_set` (`NAME=VALUE`, checked against the plant's description), as
/// `wafer-fmu simulate` runs it. Called with the GIL released.
fn run_loaded(
    loaded: &LoopFmus,
    request: &PlantRequest,
    set: &[String],
    plant_set: &[String],
    step: f64,
    stop: Option<f64>,
    progress: Option<&Py<PyAny>>,
    every: u64,
) -> Result<(Trace, Metrics), Failure> {
    let cfg = settings(set).map_err(Failure::Setting)?;
    let trajectory = trajectory_of(&cfg).map_err(Failure::Setting)?;
    request.check_settings(set).map_err(Failure::Setting)?;
    let plant_values = if loaded.plant_is_ours {
        if let Some(first) = plant_set.first() {
            return Err(Failure::Setting(format!("{first}: --map and --plant-set need --plant FILE.fmu")));
        }
        Default::default()
    } else {
        plant_values(plant_set, loaded.plant.description()).map_err(Failure::Setting)?
    };
    let mut setup = LoopSetup {
        trajectory: cfg.of("ScanTrajectory"),
        controller: cfg.of("WaferStageController"),
        plant: cfg.of("WaferStagePlant"),
        step,
        stop,
        ..LoopSetup::default()
    };
    setup.plant.extend(plant_values);
    let mut stopped: Option<PyErr> = None;
    let mut started = false;
    let mut observe = |k: u64, steps: u64| -> Result<(), HostError> {
        started = true;
        if k % every != 0 && k != steps {
            return Ok(());
        }
        Python::attach(|py| {
            let r = py.check_signals().and_then(|_| match progress {
                Some(f) => f.call1(py, (k, steps)).map(|_| ()),
                None => Ok(()),
            });
            r.map_err(|e| {
                stopped = Some(e);
                HostError(format!("stopped at step {k} of {steps}"))
            })
        })
    };
    let trace = simulate_observed(loaded, &setup, &mut observe);
    match (trace, stopped) {
        (_, Some(e)) => Err(Failure::Python(e)),
        (Ok(t), None) => {
            let m = metrics::compute(&t, &trajectory, &MetricSettings::for_controller(&setup.controller));
            Ok((t, m))
        }
        // A start value an FMU refuses before the loop starts is a bad setting.
        (Err(e), None)
            if !started && [" fmi2Set", " fmi3Set", "no variable"].iter().any(|w| e.0.contains(w)) =>
        {
            Err(Failure::Setting(e.to_string()))
        }
        (Err(e), None) => Err(Failure::Fmu(e.to_string())),
    }
}

/// The columns of a run as little-endian f64 bytes, `summary`, the command's summary line,
/// and `metrics`, the experiment's metrics of the run (`docs/model.md` §7: both errors'
/// RMS and peak, MA, MSD, settling, current, chattering, saturation); the command's CSV
/// written where `csv` says.
fn columns<'py>(
    py: Python<'py>,
    result: Result<(Trace, Metrics), Failure>,
    csv: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let (trace, m) = result?;
    let out = PyDict::new(py);
    // The command's summary line and CSV, byte for byte.
    out.set_item("summary", trace.summary().line())?;
    let metrics = PyDict::new(py);
    let figures: [(&str, f64); 13] = [
        ("rms_error", m.rms_error),
        ("peak_error", m.peak_error),
        ("rms_true_error", m.rms_true_error),
        ("peak_true_error", m.peak_true_error),
        ("peak_time", m.peak_time),
        ("ma", m.ma),
        ("msd", m.msd),
        ("settling_time", m.settling_time),
        ("rms_current", m.rms_current),
        ("peak_current", m.peak_current),
        ("chattering", m.chattering),
        ("saturation_duty", m.saturation_duty),
        ("stop_time", trace.time.last().copied().unwrap_or(0.0)),
    ];
    for (name, x) in figures {
        metrics.set_item(name, x)?;
    }
    metrics.set_item("peak_in_transition", m.peak_in_transition)?;
    out.set_item("metrics", metrics)?;
    if let Some(path) = csv {
        std::fs::write(&path, trace.to_csv())
            .map_err(|e| WaferFmuError::new_err(format!("cannot write {}: {e}", path.display())))?;
    }
    let columns: [(&str, &Vec<f64>); 7] = [
        ("time", &trace.time),
        ("reference", &trace.reference),
        ("measured", &trace.measured),
        ("position", &trace.position),
        ("error", &trace.error),
        ("true_error", &trace.true_error),
        ("current", &trace.current),
    ];
    for (name, v) in columns {
        let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        out.set_item(name, PyBytes::new(py, &bytes))?;
    }
    Ok(out)
}

/// The request of a plant (`None`: this project's `WaferStagePlant`) with its mapping,
/// interface and tolerances, as the command line makes it.
fn request_of(
    plant: Option<PathBuf>,
    map: Vec<String>,
    plant_interface: Option<String>,
    plant_rtol: Option<f64>,
    plant_atol: Option<f64>,
) -> PlantRequest {
    let defaults = PlantRequest::default();
    PlantRequest {
        plant,
        interface: plant_interface,
        rtol: plant_rtol.unwrap_or(defaults.rtol),
        atol: plant_atol.unwrap_or(defaults.atol),
        map,
        plant_set: vec![],
    }
}

/// Runs the closed loop in the native master and returns its columns (time, reference,
/// measured, position, error, true_error, current) as little-endian f64 bytes, and
/// `summary`, the command's summary line; `csv`: also writes the command's CSV there.
#[pyfunction]
#[pyo3(signature = (fmus, plant=None, map=vec![], set=vec![], plant_set=vec![], step=1e-3, stop=None,
                    progress=None, check_every=500, csv=None, plant_interface=None, plant_rtol=None,
                    plant_atol=None))]
#[allow(clippy::too_many_arguments)]
fn simulate<'py>(
    py: Python<'py>,
    fmus: PathBuf,
    plant: Option<PathBuf>,
    map: Vec<String>,
    set: Vec<String>,
    plant_set: Vec<String>,
    step: f64,
    stop: Option<f64>,
    progress: Option<Py<PyAny>>,
    check_every: u64,
    csv: Option<PathBuf>,
    plant_interface: Option<String>,
    plant_rtol: Option<f64>,
    plant_atol: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let every = check_every.max(1);
    let result = py.detach(|| -> Result<_, Failure> {
        let request =
            PlantRequest { plant_set, ..request_of(plant, map, plant_interface, plant_rtol, plant_atol) };
        let (loaded, _) = request.open(&fmus).map_err(Failure::Setting)?;
        run_loaded(&loaded, &request, &set, &request.plant_set, step, stop, progress.as_ref(), every)
    });
    columns(py, result, csv)
}

/// Checks `plant` for the loop as `wafer-fmu simulate --plant PLANT --map ... --plant-interface
/// ... --plant-rtol ... --plant-atol ...` does, without loading its binary: the interface it
/// would run as ("cs" or "me") and its description's model name; a problem raises
/// `ValueError` with the command's message.
#[pyfunction]
#[pyo3(signature = (plant, map=vec![], plant_interface=None, plant_rtol=None, plant_atol=None))]
fn check_plant(
    py: Python<'_>,
    plant: PathBuf,
    map: Vec<String>,
    plant_interface: Option<String>,
    plant_rtol: Option<f64>,
    plant_atol: Option<f64>,
) -> PyResult<(String, String)> {
    py.detach(|| {
        let (d, interface) = request_of(Some(plant), map, plant_interface, plant_rtol, plant_atol).check()?;
        let short = match interface {
            Interface::CoSimulation => "cs",
            Interface::ModelExchange => "me",
        };
        Ok((short.to_string(), d.model_name))
    })
    .map_err(|e: String| PyValueError::new_err(e))
}

/// The loop's archives loaded once (unpacked, their binaries loaded, the plant and its
/// mapping checked), for any number of runs: each [`Loop::run`] instantiates the three FMUs
/// from them, sets its start values and runs the loop of `wafer-fmu simulate`, so a run's
/// traces are the command's with the same settings, bit for bit, without the archives'
/// unpacking and loading per run. Runs on one `Loop` take turns.
#[pyclass(module = "wafer_fmu._native", frozen)]
struct Loop {
    loaded: std::sync::Mutex<LoopFmus>,
    request: PlantRequest,
}

#[pymethods]
impl Loop {
    /// Opens `fmus`/ScanTrajectory.fmu and `fmus`/WaferStageController.fmu with `plant`
    /// (`None`: `fmus`/WaferStagePlant.fmu) as `wafer-fmu simulate --fmus FMUS --plant PLANT
    /// --map ...` does; a bad plant or mapping raises `ValueError` before anything loads.
    #[new]
    #[pyo3(signature = (fmus, plant=None, map=vec![], plant_interface=None, plant_rtol=None, plant_atol=None))]
    fn new(
        py: Python<'_>,
        fmus: PathBuf,
        plant: Option<PathBuf>,
        map: Vec<String>,
        plant_interface: Option<String>,
        plant_rtol: Option<f64>,
        plant_atol: Option<f64>,
    ) -> PyResult<Self> {
        let request = request_of(plant, map, plant_interface, plant_rtol, plant_atol);
        let (loaded, _) = py.detach(|| request.open(&fmus)).map_err(PyValueError::new_err)?;
        Ok(Loop { loaded: std::sync::Mutex::new(loaded), request })
    }

    /// One run with the settings `set` (`MODEL.NAME=VALUE`) and the plant's start values
    /// `plant_set` (`NAME=VALUE`): the columns and summary of [`simulate`].
    #[pyo3(signature = (set=vec![], plant_set=vec![], step=1e-3, stop=None, progress=None, check_every=500,
                        csv=None))]
    #[allow(clippy::too_many_arguments)]
    fn run<'py>(
        &self,
        py: Python<'py>,
        set: Vec<String>,
        plant_set: Vec<String>,
        step: f64,
        stop: Option<f64>,
        progress: Option<Py<PyAny>>,
        check_every: u64,
        csv: Option<PathBuf>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let every = check_every.max(1);
        let result = py.detach(|| {
            let loaded = self
                .loaded
                .lock()
                .map_err(|_| Failure::Fmu("an earlier run of this loop panicked".into()))?;
            run_loaded(&loaded, &self.request, &set, &plant_set, step, stop, progress.as_ref(), every)
        });
        columns(py, result, csv)
    }

    /// PID's margins on this loop's plant with the plant's start values `plant_set` and the
    /// controller's settings `set` (`controller.NAME=VALUE`), at standstill, as `wafer-fmu
    /// analyze --plant` computes them: the plant's response linearised or measured through the
    /// FMU (`response`: "linearised" or "measured"; default: as analyze decides). Returns
    /// `phase_margin_deg`, `crossover_hz` (its gain crossover), `gain_margin_db`, `ms` (None
    /// where the loop has no such crossing) and `response`, the source taken.
    #[pyo3(signature = (set=vec![], plant_set=vec![], response=None))]
    fn margins<'py>(
        &self,
        py: Python<'py>,
        set: Vec<String>,
        plant_set: Vec<String>,
        response: Option<String>,
    ) -> PyResult<Bound<'py, PyDict>> {
        use wafer_fmu_tools::analyze::plant::{self as ap, ResponseSource};
        let result = py.detach(|| -> Result<_, Failure> {
            if let Some(s) = set.iter().find(|s| !s.starts_with("controller.")) {
                return Err(Failure::Setting(format!(
                    "--set {s}: the margins take controller.NAME=VALUE; the plant's values go through plant_set"
                )));
            }
            let cfg = settings(&set).map_err(Failure::Setting)?;
            let p = wafer_fmu_tools::analyze::pid_params_of(&cfg.of("WaferStageController"))
                .map_err(Failure::Setting)?;
            let loaded =
                self.loaded.lock().map_err(|_| Failure::Fmu("an earlier run of this loop panicked".into()))?;
            let values = if loaded.plant_is_ours {
                Default::default()
            } else {
                plant_values(&plant_set, loaded.plant.description()).map_err(Failure::Setting)?
            };
            let d = loaded.plant.description();
            let source = match response.as_deref() {
                Some(r) => ResponseSource::parse(r).map_err(Failure::Setting)?,
                None => ResponseSource::default_for(d, loaded.plant.interface()),
            };
            let op = wafer_fmu_tools::analyze::measure::OperatingPoint::default();
            let r = match source {
                ResponseSource::Measured => {
                    ap::measure_plant(&loaded.plant, &loaded.plant_map, &values, &loaded.plant_options, &p, op)
                }
                ResponseSource::Linearised => {
                    let path = self.request.plant.as_ref().ok_or_else(|| {
                        Failure::Setting("linearised margins need a plant archive of one's own".into())
                    })?;
                    if let Some(e) = ap::not_linearisable(d) {
                        return Err(Failure::Setting(format!("--response linearised: {e}")));
                    }
                    ap::linearise_plant(path, &loaded.plant_map, &values, &p, op)
                }
            }
            .map_err(Failure::Fmu)?;
            let m = ap::pid_margins(&p, &r);
            let words = if source == ResponseSource::Measured { "measured" } else { "linearised" };
            Ok((m, words))
        });
        let (m, words) = result?;
        let out = PyDict::new(py);
        out.set_item("phase_margin_deg", m.phase_margin().map(|c| c.value))?;
        out.set_item("crossover_hz", m.phase_margin().map(|c| wafer_fmu_tools::analyze::hz(c.w)))?;
        out.set_item("gain_margin_db", m.gain_margin().map(|c| 20.0 * c.value.log10()))?;
        out.set_item("ms", m.ms())?;
        out.set_item("response", words)?;
        Ok(out)
    }

    /// What runs the plant, in words ("StiffStage, FMI 3.0 Model Exchange (integrated by ...)").
    fn plant_summary(&self) -> PyResult<String> {
        let loaded =
            self.loaded.lock().map_err(|_| WaferFmuError::new_err("an earlier run of this loop panicked"))?;
        Ok(loaded.plant_summary())
    }
}

/// Writes the archives of one FMI version (2 or 3) into `out` as `wafer-fmu export
/// [--config FILE] --fmi-version N` does, with the FMU library inside this extension, and
/// returns their paths and the exporter's notices.
#[pyfunction]
#[pyo3(signature = (out, fmi_version=2, config=None, ssp=false))]
fn export(
    py: Python<'_>,
    out: PathBuf,
    fmi_version: u8,
    config: Option<String>,
    ssp: bool,
) -> PyResult<(Vec<PathBuf>, Vec<String>)> {
    let version = match fmi_version {
        2 => FmiVersion::V2,
        3 => FmiVersion::V3,
        v => return Err(PyValueError::new_err(format!("fmi_version = {v}; expected 2 or 3"))),
    };
    py.detach(move || {
        let cfg = match &config {
            Some(text) => Config::parse(text, "config").map_err(PyValueError::new_err)?,
            None => Config::compiled().map_err(PyValueError::new_err)?,
        };
        let lib = library_file().map_err(WaferFmuError::new_err)?;
        let opts = ExportOptions {
            libraries: vec![(Platform::Linux64, lib)],
            ssp,
            versions: vec![version],
            ..Default::default()
        };
        // The models' notices about the start values first, then the exporter's own.
        let (paths, warnings) = export_with(&cfg, &opts, &out).map_err(WaferFmuError::new_err)?;
        Ok((paths, cfg.warnings.iter().cloned().chain(warnings).collect()))
    })
}

/// The embedded FMU library written once per process to a temporary folder (removed at exit
/// with the folder's guard kept here).
static LIBRARY_FILE: std::sync::OnceLock<Result<(tempfile::TempDir, PathBuf), String>> =
    std::sync::OnceLock::new();

fn library_file() -> Result<PathBuf, String> {
    LIBRARY_FILE
        .get_or_init(|| {
            let dir = tempfile::tempdir().map_err(|e| format!("cannot make a temporary folder: {e}"))?;
            let lib = dir.path().join(wafer_fmu_tools::export::LIBRARY_FILE);
            std::fs::write(&lib, LIBRARY).map_err(|e| format!("cannot write {}: {e}", lib.display()))?;
            Ok((dir, lib))
        })
        .as_ref()
        .map(|(_, lib)| lib.clone())
        .map_err(Clone::clone)
}

/// Runs the `wafer-fmu` command line `argv` (without the program name) in this process, as
/// the Rust binary does, every subcommand and option, with the FMU library inside this
/// extension as the default `--library`; returns the exit status (0 ok, 1 failed, 2 usage).
/// Output goes to this process's stdout and stderr. The GIL is released while it runs.
#[pyfunction]
fn cli(py: Python<'_>, argv: Vec<String>) -> PyResult<u8> {
    let lib = library_file().map_err(WaferFmuError::new_err)?;
    Ok(py.detach(move || {
        wafer_fmu_tools::cli::main(std::iter::once("wafer-fmu".to_string()).chain(argv), Some(lib))
    }))
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("GENERATION_TOOL", wafer_fmu::description::GENERATION_TOOL)?;
    m.add("WaferFmuError", m.py().get_type::<WaferFmuError>())?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_class::<Loop>()?;
    m.add_function(wrap_pyfunction!(check_plant, m)?)?;
    m.add_function(wrap_pyfunction!(export, m)?)?;
    m.add_function(wrap_pyfunction!(cli, m)?)?;
    Ok(())
}
