//! The importing side: loads an `.fmu` archive (unzipped to a temporary folder, the
//! binary opened with dlopen) and drives it through its C API, as any FMI master does.
//! Used by the native master, the exporter's checks and the tests.
//!
//! The logger handed to the FMU is declared with a fixed argument list
//! `(env, instance, status, category, format, text)`: Rust cannot define a C variadic
//! function. The FMUs of this project call it with the format "%s" and one string, which
//! the C calling convention passes exactly as this call; for any other format (an FMU
//! made by another tool), the logger records the format text itself and never reads an
//! argument the FMU may not have passed.

#![allow(unsafe_code)] // loads and calls a foreign binary: every unsafe block states its SAFETY argument

use super::description::{Description, Interface};
use super::Log;
use crate::description::Kind;
use std::borrow::Cow;
use std::cell::RefCell;
use std::collections::HashMap;
use std::ffi::{CStr, CString};
use std::os::raw::{c_char, c_int};
use std::path::{Path, PathBuf};
use std::ptr;
use wafer_fmu::fmi2::types::*;

type Instantiate = unsafe extern "C" fn(
    fmi2String,
    c_int,
    fmi2String,
    fmi2String,
    *const fmi2CallbackFunctions,
    fmi2Boolean,
    fmi2Boolean,
) -> fmi2Component;
type NoArg = unsafe extern "C" fn(fmi2Component) -> c_int;
type Free = unsafe extern "C" fn(fmi2Component);
type SetDebugLogging = unsafe extern "C" fn(fmi2Component, fmi2Boolean, usize, *const fmi2String) -> c_int;
type Setup = unsafe extern "C" fn(fmi2Component, fmi2Boolean, f64, f64, fmi2Boolean, f64) -> c_int;
type GetR = unsafe extern "C" fn(fmi2Component, *const u32, usize, *mut f64) -> c_int;
type SetR = unsafe extern "C" fn(fmi2Component, *const u32, usize, *const f64) -> c_int;
type GetI = unsafe extern "C" fn(fmi2Component, *const u32, usize, *mut c_int) -> c_int;
type SetI = unsafe extern "C" fn(fmi2Component, *const u32, usize, *const c_int) -> c_int;
type DoStep = unsafe extern "C" fn(fmi2Component, f64, f64, fmi2Boolean) -> c_int;
type GetState = unsafe extern "C" fn(fmi2Component, *mut fmi2FMUstate) -> c_int;
type SetState = unsafe extern "C" fn(fmi2Component, fmi2FMUstate) -> c_int;
type StateSize = unsafe extern "C" fn(fmi2Component, fmi2FMUstate, *mut usize) -> c_int;
type Serialize = unsafe extern "C" fn(fmi2Component, fmi2FMUstate, *mut c_char, usize) -> c_int;
type Deserialize = unsafe extern "C" fn(fmi2Component, *const c_char, usize, *mut fmi2FMUstate) -> c_int;
type NewDiscreteStates = unsafe extern "C" fn(fmi2Component, *mut fmi2EventInfo) -> c_int;
type CompletedStep =
    unsafe extern "C" fn(fmi2Component, fmi2Boolean, *mut fmi2Boolean, *mut fmi2Boolean) -> c_int;
type SetTime = unsafe extern "C" fn(fmi2Component, f64) -> c_int;
type GetVec = unsafe extern "C" fn(fmi2Component, *mut f64, usize) -> c_int;
type SetVec = unsafe extern "C" fn(fmi2Component, *const f64, usize) -> c_int;
type DirectionalDerivative =
    unsafe extern "C" fn(fmi2Component, *const u32, usize, *const u32, usize, *const f64, *mut f64) -> c_int;

/// The Model Exchange functions (FMI 2.0, section 3.2), looked up for an archive opened as
/// Model Exchange.
struct MeFunctions {
    enter_event_mode: NoArg,
    new_discrete_states: NewDiscreteStates,
    enter_continuous_time_mode: NoArg,
    completed_integrator_step: CompletedStep,
    set_time: SetTime,
    set_continuous_states: SetVec,
    get_derivatives: GetVec,
    get_event_indicators: GetVec,
    get_continuous_states: GetVec,
    get_nominals: GetVec,
}

struct Functions {
    instantiate: Instantiate,
    free: Free,
    setup: Setup,
    enter_init: NoArg,
    exit_init: NoArg,
    terminate: NoArg,
    reset: NoArg,
    get_real: GetR,
    set_real: SetR,
    get_integer: GetI,
    set_integer: SetI,
    get_boolean: GetI,
    set_boolean: SetI,
    /// Co-Simulation only (an archive opened as Model Exchange need not export it).
    do_step: Option<DoStep>,
    /// Model Exchange only.
    me: Option<MeFunctions>,
    get_state: GetState,
    set_state: SetState,
    free_state: GetState,
    state_size: StateSize,
    serialize: Serialize,
    deserialize: Deserialize,
    /// `None` when the binary does not export it (an FMU that does not provide it may
    /// leave it out).
    directional_derivative: Option<DirectionalDerivative>,
    set_debug_logging: Option<SetDebugLogging>,
}

/// An error from the FMU: the call, its status and what the FMU logged.
#[derive(Debug, Clone, PartialEq)]
pub struct HostError(pub String);

impl std::fmt::Display for HostError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for HostError {}

/// An unpacked FMU with its binary loaded.
pub struct Fmu {
    interface: Interface,
    resources: CString,
    guid: CString,
    model_identifier: String,
    variables: HashMap<String, (Kind, u32)>,
    description: Description,
    // Declared after everything that may hold its function pointers' results.
    functions: Functions,
    _library: libloading::Library,
    // Last: the folder is removed after the library is unloaded (Windows cannot delete a
    // loaded DLL).
    _dir: tempfile::TempDir,
}

/// Unpacks `archive` into a new temporary folder and loads its binary
/// `binaries/<folder>/<id>.<so|dll>` (shared by the FMI 2.0 and FMI 3.0 hosts). The folder
/// must outlive the library: keep both, and drop the library first.
pub(super) fn unpack_and_load(
    archive: &Path,
    folder: &str,
    id: &str,
) -> Result<(tempfile::TempDir, libloading::Library), String> {
    let dir = tempfile::Builder::new().prefix("wafer-fmu-").tempdir().map_err(|e| e.to_string())?;
    super::unpack::unzip(archive, dir.path(), super::unpack::limits()?)?;
    let lib_path: PathBuf =
        dir.path().join("binaries").join(folder).join(format!("{id}.{}", library_extension()));
    // SAFETY: loading the FMU's binary runs its initialisers, as in any FMI host.
    let library = unsafe { libloading::Library::new(&lib_path) }.map_err(|e| {
        let text = e.to_string();
        let hint = if text.contains("undefined symbol: Py") || text.contains("undefined symbol: _Py") {
            " (the FMU calls into the Python interpreter, as pythonfmu's FMUs do: run the host with \
             LD_PRELOAD=<path of libpython3.x.so> and PYTHONPATH=<the site-packages that hold pythonfmu>)"
        } else {
            ""
        };
        format!("cannot load {}: {text}{hint}", lib_path.display())
    })?;
    Ok((dir, library))
}

/// The function `name` of a loaded binary, typed `T`.
///
/// # Safety
/// `T` must be the function's signature in the FMI headers of the binary's version.
pub(super) unsafe fn sym<T: Copy>(lib: &libloading::Library, name: &str) -> Result<T, String> {
    let cname = format!("{name}\0");
    // SAFETY: the caller names the symbol with its FMI signature T.
    unsafe { lib.get::<T>(cname.as_bytes()) }
        .map(|s| *s)
        .map_err(|e| format!("the binary does not export {name}: {e}"))
}

impl Fmu {
    /// Checks that `archive` is an FMI 2.0 Co-Simulation FMU with a binary for this
    /// platform, unpacks it and loads `binaries/<platform_folder()>/<modelIdentifier>.<so|dll>`.
    pub fn open(archive: &Path) -> Result<Self, String> {
        Self::open_as(archive, Interface::CoSimulation)
    }

    /// [`Fmu::open`] for the interface given: Co-Simulation, or Model Exchange (the
    /// `<ModelExchange>` model identifier's binary, with the Model Exchange functions).
    pub fn open_as(archive: &Path, interface: Interface) -> Result<Self, String> {
        let (description, entries) = Description::read_archive(archive)?;
        let id = match interface {
            Interface::CoSimulation => {
                description.check_co_simulation(&entries, platform_folder(), library_extension())
            }
            Interface::ModelExchange => {
                if description.fmi_version != "2.0" {
                    Err(format!(
                        "{} is an FMI {} FMU; expected FMI 2.0 (fmiVersion=\"2.0\")",
                        description.model_name, description.fmi_version
                    ))
                } else {
                    description.check_model_exchange(&entries, platform_folder(), library_extension())
                }
            }
        }
        .map_err(|e| format!("{}: {e}", archive.display()))?;
        let (dir, library) = unpack_and_load(archive, platform_folder(), &id)?;
        let variables = description
            .variables
            .iter()
            .filter_map(|v| v.kind.map(|k| (v.name.clone(), (k, v.value_reference))))
            .collect();
        let guid = description.guid.clone();
        // SAFETY: each symbol is looked up with the signature of fmi2Functions.h.
        let functions = unsafe {
            Functions {
                instantiate: sym(&library, "fmi2Instantiate")?,
                free: sym(&library, "fmi2FreeInstance")?,
                setup: sym(&library, "fmi2SetupExperiment")?,
                enter_init: sym(&library, "fmi2EnterInitializationMode")?,
                exit_init: sym(&library, "fmi2ExitInitializationMode")?,
                terminate: sym(&library, "fmi2Terminate")?,
                reset: sym(&library, "fmi2Reset")?,
                get_real: sym(&library, "fmi2GetReal")?,
                set_real: sym(&library, "fmi2SetReal")?,
                get_integer: sym(&library, "fmi2GetInteger")?,
                set_integer: sym(&library, "fmi2SetInteger")?,
                get_boolean: sym(&library, "fmi2GetBoolean")?,
                set_boolean: sym(&library, "fmi2SetBoolean")?,
                do_step: match interface {
                    Interface::CoSimulation => Some(sym(&library, "fmi2DoStep")?),
                    Interface::ModelExchange => None,
                },
                me: match interface {
                    Interface::CoSimulation => None,
                    Interface::ModelExchange => Some(MeFunctions {
                        enter_event_mode: sym(&library, "fmi2EnterEventMode")?,
                        new_discrete_states: sym(&library, "fmi2NewDiscreteStates")?,
                        enter_continuous_time_mode: sym(&library, "fmi2EnterContinuousTimeMode")?,
                        completed_integrator_step: sym(&library, "fmi2CompletedIntegratorStep")?,
                        set_time: sym(&library, "fmi2SetTime")?,
                        set_continuous_states: sym(&library, "fmi2SetContinuousStates")?,
                        get_derivatives: sym(&library, "fmi2GetDerivatives")?,
                        get_event_indicators: sym(&library, "fmi2GetEventIndicators")?,
                        get_continuous_states: sym(&library, "fmi2GetContinuousStates")?,
                        get_nominals: sym(&library, "fmi2GetNominalsOfContinuousStates")?,
                    }),
                },
                get_state: sym(&library, "fmi2GetFMUstate")?,
                set_state: sym(&library, "fmi2SetFMUstate")?,
                free_state: sym(&library, "fmi2FreeFMUstate")?,
                state_size: sym(&library, "fmi2SerializedFMUstateSize")?,
                serialize: sym(&library, "fmi2SerializeFMUstate")?,
                deserialize: sym(&library, "fmi2DeSerializeFMUstate")?,
                directional_derivative: sym(&library, "fmi2GetDirectionalDerivative").ok(),
                set_debug_logging: sym(&library, "fmi2SetDebugLogging").ok(),
            }
        };
        let uri = resource_uri(&dir.path().join("resources"));
        Ok(Fmu {
            interface,
            resources: CString::new(uri).map_err(|e| e.to_string())?,
            guid: CString::new(guid).map_err(|e| e.to_string())?,
            model_identifier: id,
            variables,
            description,
            functions,
            _library: library,
            _dir: dir,
        })
    }

    /// What the archive's modelDescription.xml declares.
    pub fn description(&self) -> &Description {
        &self.description
    }

    /// The model identifier.
    pub fn model_identifier(&self) -> &str {
        &self.model_identifier
    }

    /// The value reference and kind of variable `name`.
    pub fn variable(&self, name: &str) -> Result<(Kind, u32), HostError> {
        self.variables
            .get(name)
            .copied()
            .ok_or_else(|| HostError(format!("{} has no variable {name}", self.model_identifier)))
    }

    /// The value reference of Real variable `name`.
    pub fn real(&self, name: &str) -> Result<u32, HostError> {
        match self.variable(name)? {
            (Kind::Real, vr) => Ok(vr),
            _ => Err(HostError(format!("{}.{name} is not a Real", self.model_identifier))),
        }
    }

    /// The interface the archive was opened for.
    pub fn interface(&self) -> Interface {
        self.interface
    }

    /// Instantiates the interface the archive was opened for: a co-simulation slave, or a
    /// Model Exchange instance (fmi2ModelExchange). With `logging_on`, an FMU that declares
    /// any of the standard's status categories ([`super::description::STATUS_LOG_CATEGORIES`]) is asked for
    /// those only (fmi2SetDebugLogging), so that its traces are neither formatted nor kept;
    /// one that declares none logs what it logs with logging on.
    pub fn instantiate(&self, instance_name: &str, logging_on: bool) -> Result<Slave<'_>, HostError> {
        let messages = Box::new(RefCell::new(Log::default()));
        let callbacks = Box::new(fmi2CallbackFunctions {
            // SAFETY: see the module doc: the FMU calls it as logger(env, name, status,
            // category, "%s", text), which passes the same arguments as this signature.
            logger: unsafe { std::mem::transmute::<FixedLogger, fmi2CallbackLogger>(Some(collect_log)) },
            allocateMemory: None,
            freeMemory: None,
            stepFinished: None,
            componentEnvironment: &*messages as *const RefCell<Log> as *mut _,
        });
        let name = CString::new(instance_name).map_err(|e| HostError(e.to_string()))?;
        // SAFETY: every pointer is valid for the call; `callbacks` and `messages` outlive
        // the instance (they are freed after fmi2FreeInstance).
        let c = unsafe {
            (self.functions.instantiate)(
                name.as_ptr(),
                match self.interface {
                    Interface::CoSimulation => FMI2_CO_SIMULATION,
                    Interface::ModelExchange => FMI2_MODEL_EXCHANGE,
                },
                self.guid.as_ptr(),
                self.resources.as_ptr(),
                &*callbacks,
                FMI2_FALSE,
                fmi2Boolean::from(logging_on),
            )
        };
        if c.is_null() {
            return Err(HostError(format!(
                "fmi2Instantiate of {} returned NULL: {}",
                self.model_identifier,
                messages.borrow().joined()
            )));
        }
        let slave = Slave { fmu: self, c, _callbacks: callbacks, messages };
        if logging_on {
            slave.log_status_only();
        }
        Ok(slave)
    }
}

type FixedLogger = Option<
    unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2String, c_int, fmi2String, fmi2String, fmi2String),
>;

unsafe extern "C" fn collect_log(
    env: fmi2ComponentEnvironment,
    _instance: fmi2String,
    status: c_int,
    category: fmi2String,
    _format: fmi2String,
    text: fmi2String,
) {
    let read = |p: fmi2String| {
        if p.is_null() {
            Cow::Borrowed("")
        } else {
            // SAFETY: the FMU passes NUL-terminated strings valid during the call.
            unsafe { CStr::from_ptr(p) }.to_string_lossy()
        }
    };
    if env.is_null() {
        return;
    }
    let format = read(_format);
    // Only "%s" says that a sixth argument, a string, was passed.
    let text = if format == "%s" { read(text) } else { format };
    // SAFETY: env is the RefCell we passed as componentEnvironment.
    let sink = unsafe { &*(env as *const RefCell<Log>) };
    if let Ok(mut log) = sink.try_borrow_mut() {
        log.push(status, &read(category), &text);
    }
}

const PATH_SET: &percent_encoding::AsciiSet = &percent_encoding::CONTROLS
    .add(b' ')
    .add(b'%')
    .add(b'"')
    .add(b'#')
    .add(b'<')
    .add(b'>')
    .add(b'?')
    .add(b'`')
    .add(b'{')
    .add(b'}');

/// The `fmuResourceLocation` of a folder: `file:///abs/path` with percent-escapes; on
/// Windows `file:///C:/abs/path` (forward slashes), the form Windows importers pass.
fn resource_uri(dir: &Path) -> String {
    let path = dir.to_string_lossy();
    if cfg!(windows) {
        let path = path.replace('\\', "/");
        format!("file:///{}", percent_encoding::utf8_percent_encode(path.trim_start_matches('/'), PATH_SET))
    } else {
        format!("file://{}", percent_encoding::utf8_percent_encode(&path, PATH_SET))
    }
}

/// The FMI 2.0 platform folder of this build (`binaries/<folder>/`), from the exporter's
/// platform table: `linux64`, `win64`, and on aarch64-linux, for which FMI 2.0 names no
/// folder, the FMI 3.0 tuple `aarch64-linux` (never `linux64`, which holds x86-64 binaries).
pub fn platform_folder() -> &'static str {
    crate::export::Platform::HOST.host_folder(crate::description::FmiVersion::V2)
}

/// The file extension of FMU binaries on this platform.
pub fn library_extension() -> &'static str {
    if cfg!(windows) {
        "dll"
    } else {
        "so"
    }
}

/// A saved FMU state (freed with the slave's `free_state`).
pub struct SavedState(fmi2FMUstate);

/// One instance of an [`Fmu`].
pub struct Slave<'a> {
    fmu: &'a Fmu,
    c: fmi2Component,
    _callbacks: Box<fmi2CallbackFunctions>,
    messages: Box<RefCell<Log>>,
}

impl Slave<'_> {
    /// Ok for fmi2OK and fmi2Warning (which it returns); otherwise the model, the call, its
    /// status and what the FMU logged ([`super::check_status`]).
    #[inline]
    fn check(&self, call: &str, status: c_int) -> Result<fmi2Status, HostError> {
        match status {
            0 => return Ok(fmi2Status::fmi2OK),
            1 => return Ok(fmi2Status::fmi2Warning),
            _ => {}
        }
        self.failed(call, status)
    }

    #[cold]
    #[inline(never)]
    fn failed(&self, call: &str, status: c_int) -> Result<fmi2Status, HostError> {
        const NAMES: [&str; 6] =
            ["fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending"];
        let s = super::check_status(
            self.fmu.model_identifier.as_str(),
            call,
            status,
            &NAMES,
            &self.messages.borrow(),
        )?;
        Ok(if s == 0 { fmi2Status::fmi2OK } else { fmi2Status::fmi2Warning })
    }

    /// Asks the FMU for the log categories of its statuses only, where its description
    /// declares any ([`super::description::STATUS_LOG_CATEGORIES`]). A refusal leaves logging as instantiated
    /// (every category) and its message in the log.
    fn log_status_only(&self) {
        let Some(set) = self.fmu.functions.set_debug_logging else { return };
        let names = super::StatusCategories::of(&self.fmu.description);
        if let Some((n, pointers)) = names.pointers() {
            // SAFETY: `pointers` holds `n` NUL-terminated strings that outlive the call.
            let _ = unsafe { set(self.c, FMI2_TRUE, n, pointers) };
        }
    }

    /// The last messages the FMU logged ([`Log`]).
    pub fn messages(&self) -> Vec<String> {
        self.messages.borrow().to_vec()
    }

    /// The same, joined for an error message ([`Log::joined`]).
    pub fn log_text(&self) -> String {
        self.messages.borrow().joined()
    }

    /// The FMU this slave belongs to.
    pub fn fmu(&self) -> &Fmu {
        self.fmu
    }

    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> Result<(), HostError> {
        // SAFETY: a live instance of this FMU.
        let s = unsafe {
            (self.fmu.functions.setup)(
                self.c,
                FMI2_FALSE,
                0.0,
                start,
                fmi2Boolean::from(stop.is_some()),
                stop.unwrap_or(0.0),
            )
        };
        self.check("fmi2SetupExperiment", s).map(|_| ())
    }

    pub fn enter_initialization_mode(&mut self) -> Result<(), HostError> {
        // SAFETY: a live instance.
        let s = unsafe { (self.fmu.functions.enter_init)(self.c) };
        self.check("fmi2EnterInitializationMode", s).map(|_| ())
    }

    /// Returns the status (OK or Warning).
    pub fn exit_initialization_mode(&mut self) -> Result<fmi2Status, HostError> {
        // SAFETY: a live instance.
        let s = unsafe { (self.fmu.functions.exit_init)(self.c) };
        self.check("fmi2ExitInitializationMode", s)
    }

    pub fn terminate(&mut self) -> Result<(), HostError> {
        // SAFETY: a live instance.
        let s = unsafe { (self.fmu.functions.terminate)(self.c) };
        self.check("fmi2Terminate", s).map(|_| ())
    }

    pub fn reset(&mut self) -> Result<(), HostError> {
        // SAFETY: a live instance.
        let s = unsafe { (self.fmu.functions.reset)(self.c) };
        self.check("fmi2Reset", s).map(|_| ())
    }

    pub fn set_real(&mut self, vr: &[u32], values: &[f64]) -> Result<(), HostError> {
        assert_eq!(vr.len(), values.len());
        // SAFETY: both slices hold vr.len() elements.
        let s = unsafe { (self.fmu.functions.set_real)(self.c, vr.as_ptr(), vr.len(), values.as_ptr()) };
        self.check("fmi2SetReal", s).map(|_| ())
    }

    pub fn get_real(&mut self, vr: &[u32], out: &mut [f64]) -> Result<(), HostError> {
        assert_eq!(vr.len(), out.len());
        // SAFETY: both slices hold vr.len() elements.
        let s = unsafe { (self.fmu.functions.get_real)(self.c, vr.as_ptr(), vr.len(), out.as_mut_ptr()) };
        self.check("fmi2GetReal", s).map(|_| ())
    }

    pub fn set_integer(&mut self, vr: &[u32], values: &[i32]) -> Result<(), HostError> {
        assert_eq!(vr.len(), values.len());
        // SAFETY: both slices hold vr.len() elements.
        let s = unsafe { (self.fmu.functions.set_integer)(self.c, vr.as_ptr(), vr.len(), values.as_ptr()) };
        self.check("fmi2SetInteger", s).map(|_| ())
    }

    pub fn get_integer(&mut self, vr: &[u32], out: &mut [i32]) -> Result<(), HostError> {
        assert_eq!(vr.len(), out.len());
        // SAFETY: both slices hold vr.len() elements.
        let s = unsafe { (self.fmu.functions.get_integer)(self.c, vr.as_ptr(), vr.len(), out.as_mut_ptr()) };
        self.check("fmi2GetInteger", s).map(|_| ())
    }

    pub fn set_boolean(&mut self, vr: &[u32], values: &[bool]) -> Result<(), HostError> {
        let ints: Vec<c_int> = values.iter().map(|&b| c_int::from(b)).collect();
        // SAFETY: both slices hold vr.len() elements.
        let s = unsafe {
            (self.fmu.functions.set_boolean)(self.c, vr.as_ptr(), vr.len().min(ints.len()), ints.as_ptr())
        };
        self.check("fmi2SetBoolean", s).map(|_| ())
    }

    pub fn get_boolean(&mut self, vr: &[u32], out: &mut [bool]) -> Result<(), HostError> {
        let mut ints = vec![0 as c_int; vr.len()];
        // SAFETY: both buffers hold vr.len() elements.
        let s = unsafe { (self.fmu.functions.get_boolean)(self.c, vr.as_ptr(), vr.len(), ints.as_mut_ptr()) };
        self.check("fmi2GetBoolean", s)?;
        for (o, i) in out.iter_mut().zip(ints) {
            *o = i != 0;
        }
        Ok(())
    }

    /// Sets a start value or input by name (Real, Integer/Enumeration or Boolean).
    pub fn set_by_name(&mut self, name: &str, value: crate::description::Start) -> Result<(), HostError> {
        use crate::description::Start;
        let (kind, vr) = self.fmu.variable(name)?;
        match (kind, value) {
            (Kind::Real, Start::Real(x)) => self.set_real(&[vr], &[x]),
            (Kind::Real, Start::Integer(i)) => self.set_real(&[vr], &[f64::from(i)]),
            (Kind::Integer, Start::Integer(i)) => self.set_integer(&[vr], &[i]),
            (Kind::Boolean, Start::Boolean(b)) => self.set_boolean(&[vr], &[b]),
            (k, v) => Err(HostError(format!("{name} is a {} variable; {v:?} does not fit", k.name()))),
        }
    }

    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), HostError> {
        let do_step = self.fmu.functions.do_step.ok_or_else(|| {
            HostError(format!(
                "{}: opened as Model Exchange; fmi2DoStep is not available",
                self.fmu.model_identifier
            ))
        })?;
        // SAFETY: a live instance; the function has fmi2DoStep's signature.
        let s = unsafe { do_step(self.c, t, h, FMI2_TRUE) };
        self.check("fmi2DoStep", s).map(|_| ())
    }

    fn me(&self) -> Result<&MeFunctions, HostError> {
        self.fmu.functions.me.as_ref().ok_or_else(|| {
            HostError(format!(
                "{}: opened as Co-Simulation; the Model Exchange functions are not available",
                self.fmu.model_identifier
            ))
        })
    }

    /// fmi2EnterEventMode.
    pub fn enter_event_mode(&mut self) -> Result<(), HostError> {
        let f = self.me()?.enter_event_mode;
        // SAFETY: a live Model Exchange instance.
        let s = unsafe { f(self.c) };
        self.check("fmi2EnterEventMode", s).map(|_| ())
    }

    /// fmi2NewDiscreteStates: one step of the event iteration.
    pub fn new_discrete_states(&mut self) -> Result<fmi2EventInfo, HostError> {
        let f = self.me()?.new_discrete_states;
        let mut info = fmi2EventInfo {
            newDiscreteStatesNeeded: FMI2_FALSE,
            terminateSimulation: FMI2_FALSE,
            nominalsOfContinuousStatesChanged: FMI2_FALSE,
            valuesOfContinuousStatesChanged: FMI2_FALSE,
            nextEventTimeDefined: FMI2_FALSE,
            nextEventTime: 0.0,
        };
        // SAFETY: a live Model Exchange instance; `info` is a valid out-pointer.
        let s = unsafe { f(self.c, &mut info) };
        self.check("fmi2NewDiscreteStates", s).map(|_| info)
    }

    /// fmi2EnterContinuousTimeMode.
    pub fn enter_continuous_time_mode(&mut self) -> Result<(), HostError> {
        let f = self.me()?.enter_continuous_time_mode;
        // SAFETY: a live Model Exchange instance.
        let s = unsafe { f(self.c) };
        self.check("fmi2EnterContinuousTimeMode", s).map(|_| ())
    }

    /// fmi2CompletedIntegratorStep (no fmi2SetFMUstate before this point): returns
    /// (enterEventMode, terminateSimulation).
    pub fn completed_integrator_step(&mut self) -> Result<(bool, bool), HostError> {
        let f = self.me()?.completed_integrator_step;
        let (mut event, mut stop) = (FMI2_FALSE, FMI2_FALSE);
        // SAFETY: a live Model Exchange instance; both out-pointers are valid.
        let s = unsafe { f(self.c, FMI2_TRUE, &mut event, &mut stop) };
        self.check("fmi2CompletedIntegratorStep", s).map(|_| (event != FMI2_FALSE, stop != FMI2_FALSE))
    }

    /// fmi2SetTime.
    pub fn set_time(&mut self, t: f64) -> Result<(), HostError> {
        let f = self.me()?.set_time;
        // SAFETY: a live Model Exchange instance.
        let s = unsafe { f(self.c, t) };
        self.check("fmi2SetTime", s).map(|_| ())
    }

    /// fmi2SetContinuousStates.
    pub fn set_continuous_states(&mut self, x: &[f64]) -> Result<(), HostError> {
        let f = self.me()?.set_continuous_states;
        // SAFETY: a live Model Exchange instance; `x` holds x.len() values.
        let s = unsafe { f(self.c, x.as_ptr(), x.len()) };
        self.check("fmi2SetContinuousStates", s).map(|_| ())
    }

    fn get_vec(&mut self, call: &str, f: GetVec, out: &mut [f64]) -> Result<(), HostError> {
        // SAFETY: a live Model Exchange instance; `out` holds out.len() values.
        let s = unsafe { f(self.c, out.as_mut_ptr(), out.len()) };
        self.check(call, s).map(|_| ())
    }

    /// fmi2GetDirectionalDerivative: `dv_unknown = J dv_known`, J the partial derivatives
    /// of the `unknowns` with respect to the `knowns` (Real value references) in the
    /// current state.
    pub fn get_directional_derivative(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        dv_known: &[f64],
        dv_unknown: &mut [f64],
    ) -> Result<(), HostError> {
        assert_eq!(knowns.len(), dv_known.len());
        assert_eq!(unknowns.len(), dv_unknown.len());
        let f = self.fmu.functions.directional_derivative.ok_or_else(|| {
            HostError(format!(
                "{}: the binary does not export fmi2GetDirectionalDerivative",
                self.fmu.model_identifier
            ))
        })?;
        // SAFETY: a live instance; each slice holds the length passed with it.
        let s = unsafe {
            f(
                self.c,
                unknowns.as_ptr(),
                unknowns.len(),
                knowns.as_ptr(),
                knowns.len(),
                dv_known.as_ptr(),
                dv_unknown.as_mut_ptr(),
            )
        };
        self.check("fmi2GetDirectionalDerivative", s).map(|_| ())
    }

    /// fmi2GetDerivatives.
    pub fn get_derivatives(&mut self, dx: &mut [f64]) -> Result<(), HostError> {
        let f = self.me()?.get_derivatives;
        self.get_vec("fmi2GetDerivatives", f, dx)
    }

    /// fmi2GetEventIndicators.
    pub fn get_event_indicators(&mut self, z: &mut [f64]) -> Result<(), HostError> {
        let f = self.me()?.get_event_indicators;
        self.get_vec("fmi2GetEventIndicators", f, z)
    }

    /// fmi2GetContinuousStates.
    pub fn get_continuous_states(&mut self, x: &mut [f64]) -> Result<(), HostError> {
        let f = self.me()?.get_continuous_states;
        self.get_vec("fmi2GetContinuousStates", f, x)
    }

    /// fmi2GetNominalsOfContinuousStates.
    pub fn get_nominals_of_continuous_states(&mut self, x: &mut [f64]) -> Result<(), HostError> {
        let f = self.me()?.get_nominals;
        self.get_vec("fmi2GetNominalsOfContinuousStates", f, x)
    }

    pub fn get_state(&mut self) -> Result<SavedState, HostError> {
        let mut st: fmi2FMUstate = ptr::null_mut();
        // SAFETY: `st` is a valid out-pointer.
        let s = unsafe { (self.fmu.functions.get_state)(self.c, &mut st) };
        self.check("fmi2GetFMUstate", s).map(|_| SavedState(st))
    }

    pub fn set_state(&mut self, state: &SavedState) -> Result<(), HostError> {
        // SAFETY: a state of this FMU.
        let s = unsafe { (self.fmu.functions.set_state)(self.c, state.0) };
        self.check("fmi2SetFMUstate", s).map(|_| ())
    }

    pub fn free_state(&mut self, mut state: SavedState) -> Result<(), HostError> {
        // SAFETY: a state of this FMU; it is consumed.
        let s = unsafe { (self.fmu.functions.free_state)(self.c, &mut state.0) };
        self.check("fmi2FreeFMUstate", s).map(|_| ())
    }

    pub fn serialize_state(&mut self, state: &SavedState) -> Result<Vec<u8>, HostError> {
        let mut size = 0usize;
        // SAFETY: valid out-pointer; a state of this FMU.
        let s = unsafe { (self.fmu.functions.state_size)(self.c, state.0, &mut size) };
        self.check("fmi2SerializedFMUstateSize", s)?;
        let mut bytes = vec![0u8; size];
        // SAFETY: `bytes` holds `size` bytes.
        let s = unsafe {
            (self.fmu.functions.serialize)(self.c, state.0, bytes.as_mut_ptr() as *mut c_char, size)
        };
        self.check("fmi2SerializeFMUstate", s).map(|_| bytes)
    }

    pub fn deserialize_state(&mut self, bytes: &[u8]) -> Result<SavedState, HostError> {
        let mut st: fmi2FMUstate = ptr::null_mut();
        // SAFETY: `bytes` is valid for its length; `st` a valid out-pointer.
        let s = unsafe {
            (self.fmu.functions.deserialize)(self.c, bytes.as_ptr() as *const c_char, bytes.len(), &mut st)
        };
        self.check("fmi2DeSerializeFMUstate", s).map(|_| SavedState(st))
    }
}

impl Drop for Slave<'_> {
    fn drop(&mut self) {
        // SAFETY: the instance is live and freed exactly once.
        unsafe { (self.fmu.functions.free)(self.c) };
    }
}
