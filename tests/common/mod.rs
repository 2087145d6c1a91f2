//! Shared helpers of the C-API tests: the built cdylib opened with libloading and driven
//! through raw `extern "C"` function pointers, exactly as an FMI host calls it.
//!
//! Nothing here goes through the crate's Rust API except constants (GUIDs, value
//! references, variable metadata) and the exporter.

#![allow(dead_code, non_snake_case, clippy::missing_safety_doc, clippy::type_complexity)]

mod cdylib;

use libloading::Library;
use std::ffi::{CStr, CString};
use std::os::raw::{c_char, c_int};
use std::path::{Path, PathBuf};
use std::ptr;
use std::sync::{Mutex, OnceLock};

pub use wafer_fmu::description::{Causality, ModelMeta, VarType};
pub use wafer_fmu::fmi2::types::fmi2Status::{self, *};
pub use wafer_fmu::fmi2::types::*;
pub use wafer_fmu::models::{
    scan_trajectory as traj, wafer_stage_controller as ctrl, wafer_stage_plant as plant,
    wafer_stage_testbed as testbed,
};

/// The 34 functions of the FMI 2.0 Co-Simulation interface (25 common + 9 CS).
pub const FUNCTIONS: [&str; 34] = [
    "fmi2GetTypesPlatform",
    "fmi2GetVersion",
    "fmi2SetDebugLogging",
    "fmi2Instantiate",
    "fmi2FreeInstance",
    "fmi2SetupExperiment",
    "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode",
    "fmi2Terminate",
    "fmi2Reset",
    "fmi2GetReal",
    "fmi2GetInteger",
    "fmi2GetBoolean",
    "fmi2GetString",
    "fmi2SetReal",
    "fmi2SetInteger",
    "fmi2SetBoolean",
    "fmi2SetString",
    "fmi2GetFMUstate",
    "fmi2SetFMUstate",
    "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize",
    "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative",
    "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives",
    "fmi2DoStep",
    "fmi2CancelStep",
    "fmi2GetStatus",
    "fmi2GetRealStatus",
    "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus",
    "fmi2GetStringStatus",
];

type C = fmi2Component;
type Vr = fmi2ValueReference;

/// Every function of the interface, with the signatures of `fmi2FunctionTypes.h`.
pub struct Api {
    pub path: PathBuf,
    pub GetTypesPlatform: unsafe extern "C" fn() -> *const c_char,
    pub GetVersion: unsafe extern "C" fn() -> *const c_char,
    pub SetDebugLogging: unsafe extern "C" fn(C, fmi2Boolean, usize, *const fmi2String) -> fmi2Status,
    pub Instantiate: unsafe extern "C" fn(
        fmi2String,
        c_int,
        fmi2String,
        fmi2String,
        *const fmi2CallbackFunctions,
        fmi2Boolean,
        fmi2Boolean,
    ) -> C,
    pub FreeInstance: unsafe extern "C" fn(C),
    pub SetupExperiment: unsafe extern "C" fn(C, fmi2Boolean, f64, f64, fmi2Boolean, f64) -> fmi2Status,
    pub EnterInitializationMode: unsafe extern "C" fn(C) -> fmi2Status,
    pub ExitInitializationMode: unsafe extern "C" fn(C) -> fmi2Status,
    pub Terminate: unsafe extern "C" fn(C) -> fmi2Status,
    pub Reset: unsafe extern "C" fn(C) -> fmi2Status,
    pub GetReal: unsafe extern "C" fn(C, *const Vr, usize, *mut f64) -> fmi2Status,
    pub GetInteger: unsafe extern "C" fn(C, *const Vr, usize, *mut c_int) -> fmi2Status,
    pub GetBoolean: unsafe extern "C" fn(C, *const Vr, usize, *mut fmi2Boolean) -> fmi2Status,
    pub GetString: unsafe extern "C" fn(C, *const Vr, usize, *mut fmi2String) -> fmi2Status,
    pub SetReal: unsafe extern "C" fn(C, *const Vr, usize, *const f64) -> fmi2Status,
    pub SetInteger: unsafe extern "C" fn(C, *const Vr, usize, *const c_int) -> fmi2Status,
    pub SetBoolean: unsafe extern "C" fn(C, *const Vr, usize, *const fmi2Boolean) -> fmi2Status,
    pub SetString: unsafe extern "C" fn(C, *const Vr, usize, *const fmi2String) -> fmi2Status,
    pub GetFMUstate: unsafe extern "C" fn(C, *mut fmi2FMUstate) -> fmi2Status,
    pub SetFMUstate: unsafe extern "C" fn(C, fmi2FMUstate) -> fmi2Status,
    pub FreeFMUstate: unsafe extern "C" fn(C, *mut fmi2FMUstate) -> fmi2Status,
    pub SerializedFMUstateSize: unsafe extern "C" fn(C, fmi2FMUstate, *mut usize) -> fmi2Status,
    pub SerializeFMUstate: unsafe extern "C" fn(C, fmi2FMUstate, *mut fmi2Byte, usize) -> fmi2Status,
    pub DeSerializeFMUstate: unsafe extern "C" fn(C, *const fmi2Byte, usize, *mut fmi2FMUstate) -> fmi2Status,
    pub GetDirectionalDerivative:
        unsafe extern "C" fn(C, *const Vr, usize, *const Vr, usize, *const f64, *mut f64) -> fmi2Status,
    pub SetRealInputDerivatives:
        unsafe extern "C" fn(C, *const Vr, usize, *const fmi2Integer, *const f64) -> fmi2Status,
    pub GetRealOutputDerivatives:
        unsafe extern "C" fn(C, *const Vr, usize, *const fmi2Integer, *mut f64) -> fmi2Status,
    pub DoStep: unsafe extern "C" fn(C, f64, f64, fmi2Boolean) -> fmi2Status,
    pub CancelStep: unsafe extern "C" fn(C) -> fmi2Status,
    pub GetStatus: unsafe extern "C" fn(C, c_int, *mut fmi2Status) -> fmi2Status,
    pub GetRealStatus: unsafe extern "C" fn(C, c_int, *mut f64) -> fmi2Status,
    pub GetIntegerStatus: unsafe extern "C" fn(C, c_int, *mut c_int) -> fmi2Status,
    pub GetBooleanStatus: unsafe extern "C" fn(C, c_int, *mut fmi2Boolean) -> fmi2Status,
    pub GetStringStatus: unsafe extern "C" fn(C, c_int, *mut fmi2String) -> fmi2Status,
    // Last: the library outlives every pointer above.
    pub lib: Library,
}

// SAFETY: plain function pointers into a library that is never unloaded while in use.
unsafe impl Sync for Api {}
unsafe impl Send for Api {}

unsafe fn sym<T: Copy>(lib: &Library, name: &str) -> T {
    let cname = format!("{name}\0");
    // SAFETY: the caller gives the symbol's FMI signature.
    match unsafe { lib.get::<T>(cname.as_bytes()) } {
        Ok(s) => *s,
        Err(e) => panic!("the library does not export {name}: {e}"),
    }
}

impl Api {
    /// Opens a shared library holding the three FMUs.
    pub fn load(path: &Path) -> Api {
        // SAFETY: loading the crate's own cdylib.
        let lib =
            unsafe { Library::new(path) }.unwrap_or_else(|e| panic!("cannot dlopen {}: {e}", path.display()));
        // SAFETY: each symbol is looked up with its fmi2FunctionTypes.h signature.
        unsafe {
            Api {
                path: path.to_path_buf(),
                GetTypesPlatform: sym(&lib, "fmi2GetTypesPlatform"),
                GetVersion: sym(&lib, "fmi2GetVersion"),
                SetDebugLogging: sym(&lib, "fmi2SetDebugLogging"),
                Instantiate: sym(&lib, "fmi2Instantiate"),
                FreeInstance: sym(&lib, "fmi2FreeInstance"),
                SetupExperiment: sym(&lib, "fmi2SetupExperiment"),
                EnterInitializationMode: sym(&lib, "fmi2EnterInitializationMode"),
                ExitInitializationMode: sym(&lib, "fmi2ExitInitializationMode"),
                Terminate: sym(&lib, "fmi2Terminate"),
                Reset: sym(&lib, "fmi2Reset"),
                GetReal: sym(&lib, "fmi2GetReal"),
                GetInteger: sym(&lib, "fmi2GetInteger"),
                GetBoolean: sym(&lib, "fmi2GetBoolean"),
                GetString: sym(&lib, "fmi2GetString"),
                SetReal: sym(&lib, "fmi2SetReal"),
                SetInteger: sym(&lib, "fmi2SetInteger"),
                SetBoolean: sym(&lib, "fmi2SetBoolean"),
                SetString: sym(&lib, "fmi2SetString"),
                GetFMUstate: sym(&lib, "fmi2GetFMUstate"),
                SetFMUstate: sym(&lib, "fmi2SetFMUstate"),
                FreeFMUstate: sym(&lib, "fmi2FreeFMUstate"),
                SerializedFMUstateSize: sym(&lib, "fmi2SerializedFMUstateSize"),
                SerializeFMUstate: sym(&lib, "fmi2SerializeFMUstate"),
                DeSerializeFMUstate: sym(&lib, "fmi2DeSerializeFMUstate"),
                GetDirectionalDerivative: sym(&lib, "fmi2GetDirectionalDerivative"),
                SetRealInputDerivatives: sym(&lib, "fmi2SetRealInputDerivatives"),
                GetRealOutputDerivatives: sym(&lib, "fmi2GetRealOutputDerivatives"),
                DoStep: sym(&lib, "fmi2DoStep"),
                CancelStep: sym(&lib, "fmi2CancelStep"),
                GetStatus: sym(&lib, "fmi2GetStatus"),
                GetRealStatus: sym(&lib, "fmi2GetRealStatus"),
                GetIntegerStatus: sym(&lib, "fmi2GetIntegerStatus"),
                GetBooleanStatus: sym(&lib, "fmi2GetBooleanStatus"),
                GetStringStatus: sym(&lib, "fmi2GetStringStatus"),
                lib,
            }
        }
    }
}

/// The cdylib the tests open ([`cdylib::beside_the_tests`]).
pub fn lib_path() -> PathBuf {
    cdylib::beside_the_tests(if cfg!(windows) { "wafer_fmu.dll" } else { "libwafer_fmu.so" })
}

/// The library, opened once per test process.
pub fn api() -> &'static Api {
    static API: OnceLock<Api> = OnceLock::new();
    API.get_or_init(|| Api::load(&lib_path()))
}

// ---------------------------------------------------------------- logging

/// One call of the logger.
#[derive(Debug, Clone)]
pub struct Message {
    pub instance: String,
    pub status: c_int,
    pub category: String,
    pub format: String,
    pub text: String,
}

impl std::fmt::Display for Message {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "[{} {} {}] {}", self.instance, self.status, self.category, self.text)
    }
}

/// The per-instance sink passed as `componentEnvironment`.
#[derive(Debug, Default)]
pub struct Log {
    pub messages: Mutex<Vec<Message>>,
}

impl Log {
    pub fn take(&self) -> Vec<Message> {
        std::mem::take(&mut *self.messages.lock().unwrap())
    }

    pub fn all(&self) -> Vec<Message> {
        self.messages.lock().unwrap().clone()
    }

    pub fn clear(&self) {
        self.messages.lock().unwrap().clear();
    }
}

fn read(p: fmi2String) -> String {
    if p.is_null() {
        "<NULL>".into()
    } else {
        // SAFETY: the FMU passes NUL-terminated strings valid during the call.
        unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
    }
}

/// The logger with the 6 arguments the FMU passes: (env, instanceName, status, category,
/// "%s", text). The text is formatted with the C library's snprintf using the format the
/// FMU passed (as a printf-style host would), but only when that format is "%s": any
/// other format is recorded as a violation instead of being interpreted.
pub unsafe extern "C" fn collect_log(
    env: fmi2ComponentEnvironment,
    instance: fmi2String,
    status: c_int,
    category: fmi2String,
    format: fmi2String,
    text: fmi2String,
) {
    if env.is_null() {
        return;
    }
    // SAFETY: env is the `Log` we passed as componentEnvironment.
    let log = unsafe { &*(env as *const Log) };
    let fmt = read(format);
    let text = if fmt == "%s" && !text.is_null() {
        let mut buf = vec![0u8; 4096];
        // SAFETY: "%s" consumes exactly the one string argument given.
        let n = unsafe { libc::snprintf(buf.as_mut_ptr() as *mut c_char, buf.len(), format, text) };
        if n < 0 {
            "<snprintf failed>".into()
        } else {
            let len = (n as usize).min(buf.len() - 1);
            // Prefer the full text when it was truncated by the buffer.
            if (n as usize) < buf.len() {
                String::from_utf8_lossy(&buf[..len]).into_owned()
            } else {
                read(text)
            }
        }
    } else {
        format!("<format {fmt:?}, not \"%s\": text not interpreted>")
    };
    let m = Message { instance: read(instance), status, category: read(category), format: fmt, text };
    if let Ok(mut v) = log.messages.lock() {
        v.push(m);
    }
}

type FixedLogger = Option<
    unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2String, c_int, fmi2String, fmi2String, fmi2String),
>;

/// The callback struct for `log`.
pub fn callbacks(log: &Log) -> fmi2CallbackFunctions {
    fmi2CallbackFunctions {
        // SAFETY: the FMU calls the logger as logger(env, name, status, category, "%s", text),
        // which passes the same arguments as this fixed signature in the C calling convention.
        logger: unsafe { std::mem::transmute::<FixedLogger, fmi2CallbackLogger>(Some(collect_log)) },
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: log as *const Log as *mut _,
    }
}

// ---------------------------------------------------------------- models

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Model {
    Trajectory,
    Plant,
    Controller,
    /// The three components composed in one FMU; its doStep must span a whole number of
    /// its internal `step`.
    Testbed,
}

impl Model {
    /// The three loop FMUs.
    pub const ALL: [Model; 3] = [Model::Trajectory, Model::Plant, Model::Controller];
    /// Every model of the binary: the three loop FMUs and the testbed
    /// (`ModelMeta::all()`'s order).
    pub const EVERY: [Model; 4] = [Model::Trajectory, Model::Plant, Model::Controller, Model::Testbed];

    pub fn meta(self) -> &'static ModelMeta {
        match self {
            Model::Trajectory => &traj::MODEL,
            Model::Plant => &plant::MODEL,
            Model::Controller => &ctrl::MODEL,
            Model::Testbed => &testbed::MODEL,
        }
    }

    pub fn guid(self) -> &'static str {
        self.meta().guid
    }

    pub fn id(self) -> &'static str {
        self.meta().model_identifier
    }

    /// Real outputs, for comparing runs.
    pub fn outputs(self) -> Vec<u32> {
        self.meta()
            .variables
            .iter()
            .filter(|v| v.causality == Causality::Output && v.ty == VarType::Real)
            .map(|v| v.vr)
            .collect()
    }

    /// Number of value references of a base type (Integer includes Enumeration).
    pub fn count(self, ty: VarType) -> usize {
        let m = self.meta();
        match ty {
            VarType::Real => m.reals.len(),
            VarType::Integer | VarType::Enumeration => m.integers.len(),
            VarType::Boolean => m.booleans.len(),
        }
    }

    /// A variable's metadata by name.
    pub fn var(self, name: &str) -> &'static wafer_fmu::description::VarMeta {
        self.meta().by_name(name).unwrap_or_else(|| panic!("{} has no {name}", self.id()))
    }
}

/// The controller's `algorithm` PID (the start value is ANN_FSA).
pub const PID: i32 = 1;

/// Every controller algorithm: the values of the `Algorithm` enumeration and their names.
pub const ALGORITHMS: [(i32, &str); 4] = [(1, "PID"), (2, "SMC"), (3, "FOSTA"), (4, "ANN_FSA")];

/// The name of an `algorithm` value.
pub fn algorithm_name(a: i32) -> &'static str {
    ALGORITHMS.iter().find(|(v, _)| *v == a).map_or("?", |(_, n)| n)
}

/// The (model, algorithm) pairs a matrix runs: the controller once per algorithm, the other
/// models once (algorithm 0, unused).
pub fn variants(models: &[Model]) -> Vec<(Model, i32)> {
    models
        .iter()
        .flat_map(|&m| {
            if m == Model::Controller {
                ALGORITHMS.iter().map(|&(a, _)| (m, a)).collect::<Vec<_>>()
            } else {
                vec![(m, 0)]
            }
        })
        .collect()
}

/// A model and algorithm for messages: `WaferStageController/SMC`, `WaferStagePlant`.
pub fn variant_id(m: Model, algorithm: i32) -> String {
    if m == Model::Controller {
        format!("{}/{}", m.id(), algorithm_name(algorithm))
    } else {
        m.id().to_string()
    }
}

// ---------------------------------------------------------------- instances

/// Arguments of fmi2Instantiate.
#[derive(Debug, Clone)]
pub struct Args {
    pub name: Option<String>,
    pub fmu_type: c_int,
    pub guid: Option<String>,
    pub resources: Option<String>,
    pub logging_on: bool,
    pub with_logger: bool,
}

impl Args {
    pub fn new(model: Model) -> Args {
        Args {
            name: Some(format!("{}_1", model.id())),
            fmu_type: FMI2_CO_SIMULATION,
            guid: Some(model.guid().to_string()),
            resources: None,
            logging_on: false,
            with_logger: true,
        }
    }
}

/// One instance, freed on drop. Each owns its log (the `componentEnvironment`).
pub struct Inst {
    pub api: &'static Api,
    pub c: fmi2Component,
    pub model: Model,
    /// The controller algorithm the helpers (re)apply: [`Inst::with_algorithm`] sets it, and
    /// [`normal_run`] and [`Inst::reapply`] set the controller's `algorithm` to it (PID
    /// unless chosen; unused for the other models).
    pub algorithm: i32,
    pub log: Box<Log>,
    _callbacks: Box<fmi2CallbackFunctions>,
}

// SAFETY: an instance is used by one thread at a time (it is moved, never shared).
unsafe impl Send for Inst {}

/// Calls fmi2Instantiate; on NULL returns the messages logged.
pub fn instantiate_with(api: &'static Api, model: Model, args: &Args) -> Result<Inst, Vec<Message>> {
    let log = Box::<Log>::default();
    let mut cb = Box::new(callbacks(&log));
    if !args.with_logger {
        cb.logger = None;
    }
    let name = args.name.as_ref().map(|s| CString::new(s.as_str()).unwrap());
    let guid = args.guid.as_ref().map(|s| CString::new(s.as_str()).unwrap());
    let res = args.resources.as_ref().map(|s| CString::new(s.as_str()).unwrap());
    let p = |s: &Option<CString>| s.as_ref().map_or(ptr::null(), |s| s.as_ptr());
    // SAFETY: valid strings or NULL, a valid callback struct.
    let c = unsafe {
        (api.Instantiate)(
            p(&name),
            args.fmu_type,
            p(&guid),
            p(&res),
            &*cb,
            FMI2_FALSE,
            fmi2Boolean::from(args.logging_on),
        )
    };
    if c.is_null() {
        return Err(log.take());
    }
    Ok(Inst { api, c, model, algorithm: PID, log, _callbacks: cb })
}

impl Drop for Inst {
    fn drop(&mut self) {
        if !self.c.is_null() {
            // SAFETY: a live instance, freed once.
            unsafe { (self.api.FreeInstance)(self.c) };
            self.c = ptr::null_mut();
        }
    }
}

/// Checks of one call, with the log it produced.
pub fn describe(msgs: &[Message]) -> String {
    if msgs.is_empty() {
        "(nothing logged)".into()
    } else {
        msgs.iter().map(|m| m.to_string()).collect::<Vec<_>>().join("\n    ")
    }
}

impl Inst {
    /// An instance of `model` with the compiled start values, logging off.
    pub fn new(model: Model) -> Inst {
        Self::with(model, &Args::new(model))
    }

    /// An instance with logging on (every category).
    pub fn logging(model: Model) -> Inst {
        Self::with(model, &Args { logging_on: true, ..Args::new(model) })
    }

    pub fn with(model: Model, args: &Args) -> Inst {
        instantiate_with(api(), model, args)
            .unwrap_or_else(|m| panic!("fmi2Instantiate({}) returned NULL: {}", model.id(), describe(&m)))
    }

    /// The controller's algorithm set to PID; no-op for the other models.
    pub fn pid(self) -> Inst {
        self.with_algorithm(PID)
    }

    /// The controller's algorithm set to `a` (and remembered for [`Inst::reapply`]); no-op
    /// for the other models (`a` = 0 there).
    pub fn with_algorithm(mut self, a: i32) -> Inst {
        if self.model == Model::Controller {
            self.algorithm = a;
            self.reapply();
        }
        self
    }

    /// Sets the controller's algorithm again to the remembered one (after fmi2Reset, which
    /// restores the start value ANN_FSA); no-op for the other models.
    #[track_caller]
    pub fn reapply(&self) {
        if self.model == Model::Controller {
            let a = self.algorithm;
            self.ok(
                self.set_integer(&[ctrl::vr::ALGORITHM], &[a]),
                &format!("fmi2SetInteger(algorithm = {})", algorithm_name(a)),
            );
        }
    }

    /// Asserts `got == fmi2OK`, printing the log otherwise.
    #[track_caller]
    pub fn ok(&self, got: fmi2Status, what: &str) {
        assert_eq!(got, fmi2OK, "{}: {what}: {}", self.model.id(), describe(&self.log.all()));
    }

    /// Asserts `got == want` and that the call logged a message containing `needle` (or
    /// one of its `|`-separated alternatives) with a status >= fmi2Warning (fmi2Error for
    /// an error). Clears the log.
    #[track_caller]
    pub fn refused(&self, got: fmi2Status, want: fmi2Status, needle: &str, what: &str) {
        let msgs = self.log.take();
        assert_eq!(
            got,
            want,
            "{}: {what}: expected {want:?}, got {got:?}; log: {}",
            self.model.id(),
            describe(&msgs)
        );
        let min = if want >= fmi2Error { fmi2Error as c_int } else { fmi2Warning as c_int };
        assert!(
            msgs.iter().any(|m| needle.split('|').any(|n| m.text.contains(n)) && m.status >= min),
            "{}: {what}: returned {got:?} but logged no message containing {needle:?} (status >= {min}); log: {}",
            self.model.id(),
            describe(&msgs)
        );
        for m in &msgs {
            assert_eq!(m.format, "%s", "logger called with format {:?}", m.format);
        }
    }

    /// fmi2ExitInitializationMode, asserting fmi2OK or fmi2Warning (ANN_FSA with the
    /// paper's gains warns that Theorem 1 does not cover them) and no error logged.
    #[track_caller]
    pub fn exit_ok(&self, what: &str) {
        self.expect_done(what, |i| i.exit());
    }

    /// Makes the call and checks it returned fmi2OK or fmi2Warning without logging an
    /// error (the log is kept).
    #[track_caller]
    pub fn expect_done(&self, what: &str, f: impl FnOnce(&Inst) -> fmi2Status) {
        let before = self.log.all().len();
        let got = f(self);
        let msgs = self.log.all().split_off(before);
        assert!(
            got == fmi2OK || got == fmi2Warning,
            "{}: {what}: expected fmi2OK or fmi2Warning, got {got:?}; log: {}",
            self.model.id(),
            describe(&msgs)
        );
        let errors: Vec<&Message> = msgs.iter().filter(|m| m.status >= fmi2Error as c_int).collect();
        assert!(errors.is_empty(), "{}: {what}: {got:?} but logged errors: {errors:?}", self.model.id());
    }

    /// Clears the log, makes the call and checks its status: for fmi2OK that no error was
    /// logged, otherwise as [`Inst::refused`].
    #[track_caller]
    pub fn expect(&self, want: fmi2Status, needle: &str, what: &str, f: impl FnOnce(&Inst) -> fmi2Status) {
        self.log.clear();
        let got = f(self);
        if want == fmi2OK {
            let msgs = self.log.take();
            assert_eq!(got, fmi2OK, "{}: {what}: expected fmi2OK; log: {}", self.model.id(), describe(&msgs));
            let errors: Vec<Message> = msgs.into_iter().filter(|m| m.status >= fmi2Error as c_int).collect();
            assert!(
                errors.is_empty(),
                "{}: {what}: fmi2OK but logged errors: {}",
                self.model.id(),
                describe(&errors)
            );
        } else {
            self.refused(got, want, needle, what);
        }
    }

    // ------------------------------------------------ raw calls (return the status)

    pub fn setup(&self, start: f64, stop: Option<f64>) -> fmi2Status {
        // SAFETY: a live instance.
        unsafe {
            (self.api.SetupExperiment)(
                self.c,
                FMI2_FALSE,
                0.0,
                start,
                fmi2Boolean::from(stop.is_some()),
                stop.unwrap_or(0.0),
            )
        }
    }
    pub fn enter(&self) -> fmi2Status {
        // SAFETY: a live instance.
        unsafe { (self.api.EnterInitializationMode)(self.c) }
    }
    pub fn exit(&self) -> fmi2Status {
        // SAFETY: a live instance.
        unsafe { (self.api.ExitInitializationMode)(self.c) }
    }
    pub fn terminate(&self) -> fmi2Status {
        // SAFETY: a live instance.
        unsafe { (self.api.Terminate)(self.c) }
    }
    pub fn reset(&self) -> fmi2Status {
        // SAFETY: a live instance.
        unsafe { (self.api.Reset)(self.c) }
    }
    pub fn do_step(&self, t: f64, h: f64) -> fmi2Status {
        // SAFETY: a live instance.
        unsafe { (self.api.DoStep)(self.c, t, h, FMI2_TRUE) }
    }
    pub fn get_real(&self, vr: &[u32]) -> (fmi2Status, Vec<f64>) {
        let mut out = vec![f64::from_bits(0x7ff8_dead_beef_0001); vr.len()];
        // SAFETY: both arrays hold vr.len() elements.
        let s = unsafe { (self.api.GetReal)(self.c, vr.as_ptr(), vr.len(), out.as_mut_ptr()) };
        (s, out)
    }
    pub fn get_integer(&self, vr: &[u32]) -> (fmi2Status, Vec<i32>) {
        let mut out = vec![-123_456_789; vr.len()];
        // SAFETY: both arrays hold vr.len() elements.
        let s = unsafe { (self.api.GetInteger)(self.c, vr.as_ptr(), vr.len(), out.as_mut_ptr()) };
        (s, out)
    }
    pub fn get_boolean(&self, vr: &[u32]) -> (fmi2Status, Vec<i32>) {
        let mut out = vec![-7; vr.len()];
        // SAFETY: both arrays hold vr.len() elements.
        let s = unsafe { (self.api.GetBoolean)(self.c, vr.as_ptr(), vr.len(), out.as_mut_ptr()) };
        (s, out)
    }
    pub fn set_real(&self, vr: &[u32], v: &[f64]) -> fmi2Status {
        assert_eq!(vr.len(), v.len());
        // SAFETY: both arrays hold vr.len() elements.
        unsafe { (self.api.SetReal)(self.c, vr.as_ptr(), vr.len(), v.as_ptr()) }
    }
    pub fn set_integer(&self, vr: &[u32], v: &[i32]) -> fmi2Status {
        assert_eq!(vr.len(), v.len());
        // SAFETY: both arrays hold vr.len() elements.
        unsafe { (self.api.SetInteger)(self.c, vr.as_ptr(), vr.len(), v.as_ptr()) }
    }
    pub fn set_boolean(&self, vr: &[u32], v: &[i32]) -> fmi2Status {
        assert_eq!(vr.len(), v.len());
        // SAFETY: both arrays hold vr.len() elements.
        unsafe { (self.api.SetBoolean)(self.c, vr.as_ptr(), vr.len(), v.as_ptr()) }
    }
    pub fn real_status(&self, kind: c_int) -> (fmi2Status, f64) {
        let mut v = f64::NAN;
        // SAFETY: valid out-pointer.
        let s = unsafe { (self.api.GetRealStatus)(self.c, kind, &mut v) };
        (s, v)
    }
    pub fn get_state(&self, st: &mut fmi2FMUstate) -> fmi2Status {
        // SAFETY: valid out-pointer.
        unsafe { (self.api.GetFMUstate)(self.c, st) }
    }
    pub fn set_state(&self, st: fmi2FMUstate) -> fmi2Status {
        // SAFETY: a state of this FMU (or a deliberately foreign one).
        unsafe { (self.api.SetFMUstate)(self.c, st) }
    }
    pub fn free_state(&self, st: &mut fmi2FMUstate) -> fmi2Status {
        // SAFETY: valid pointer to a state or to NULL.
        unsafe { (self.api.FreeFMUstate)(self.c, st) }
    }
    pub fn state_size(&self, st: fmi2FMUstate) -> (fmi2Status, usize) {
        let mut n = usize::MAX;
        // SAFETY: valid out-pointer.
        let s = unsafe { (self.api.SerializedFMUstateSize)(self.c, st, &mut n) };
        (s, n)
    }
    /// fmi2SerializedFMUstateSize + fmi2SerializeFMUstate, asserting OK.
    #[track_caller]
    pub fn serialize(&self, st: fmi2FMUstate) -> Vec<u8> {
        let (s, n) = self.state_size(st);
        self.ok(s, "fmi2SerializedFMUstateSize");
        let mut buf = vec![0u8; n];
        // SAFETY: the buffer holds n bytes.
        let s = unsafe { (self.api.SerializeFMUstate)(self.c, st, buf.as_mut_ptr() as *mut fmi2Byte, n) };
        self.ok(s, "fmi2SerializeFMUstate");
        buf
    }
    pub fn deserialize(&self, bytes: &[u8], st: &mut fmi2FMUstate) -> fmi2Status {
        // SAFETY: bytes valid for their length; valid out-pointer.
        unsafe { (self.api.DeSerializeFMUstate)(self.c, bytes.as_ptr() as *const fmi2Byte, bytes.len(), st) }
    }

    // ------------------------------------------------ checked conveniences

    #[track_caller]
    pub fn real(&self, vr: u32) -> f64 {
        let (s, v) = self.get_real(&[vr]);
        self.ok(s, &format!("fmi2GetReal(vr {vr})"));
        v[0]
    }
    #[track_caller]
    pub fn integer(&self, vr: u32) -> i32 {
        let (s, v) = self.get_integer(&[vr]);
        self.ok(s, &format!("fmi2GetInteger(vr {vr})"));
        v[0]
    }
    #[track_caller]
    pub fn boolean(&self, vr: u32) -> i32 {
        let (s, v) = self.get_boolean(&[vr]);
        self.ok(s, &format!("fmi2GetBoolean(vr {vr})"));
        v[0]
    }
    /// fmi2GetRealStatus(fmi2LastSuccessfulTime), asserting OK.
    #[track_caller]
    pub fn time(&self) -> f64 {
        let (s, t) = self.real_status(FMI2_LAST_SUCCESSFUL_TIME);
        self.ok(s, "fmi2GetRealStatus(fmi2LastSuccessfulTime)");
        t
    }
    /// setupExperiment(start, stop), enter and exit initialization, asserting OK.
    #[track_caller]
    pub fn init(&self, start: f64, stop: Option<f64>) {
        self.ok(self.setup(start, stop), "fmi2SetupExperiment");
        self.ok(self.enter(), "fmi2EnterInitializationMode");
        let s = self.exit();
        assert!(
            s == fmi2OK || s == fmi2Warning,
            "fmi2ExitInitializationMode: {s:?}: {}",
            describe(&self.log.all())
        );
    }
    /// A step from the current time, asserting OK.
    #[track_caller]
    pub fn step(&self, h: f64) {
        let t = self.time();
        let s = self.do_step(t, h);
        self.ok(s, &format!("fmi2DoStep({t}, {h})"));
    }
    #[track_caller]
    pub fn outputs_bits(&self) -> Vec<u64> {
        let vr = self.model.outputs();
        let (s, v) = self.get_real(&vr);
        self.ok(s, "fmi2GetReal(outputs)");
        v.into_iter().map(f64::to_bits).collect()
    }
}

// ---------------------------------------------------------------- standard runs

/// Step size of the standard runs.
pub const H: f64 = 1e-3;

/// Inputs applied before step k of a standard run (deterministic, varying).
pub fn drive(inst: &Inst, k: usize) {
    let t = k as f64 * H;
    match inst.model {
        Model::Trajectory | Model::Testbed => {}
        Model::Plant => {
            let i = 0.8 * (2.0 * std::f64::consts::PI * 3.0 * t).sin() + 0.1;
            inst.ok(
                inst.set_real(&[plant::vr::CURRENT, plant::vr::EXTERNAL_FORCE], &[i, 0.05 * t]),
                "set inputs",
            );
        }
        Model::Controller => {
            let r = 0.01 * (1.0 - (-5.0 * t).exp());
            let v = 0.05 * (-5.0 * t).exp();
            let p = 0.009 * (1.0 - (-4.0 * t).exp()) + 1e-6 * ((k * 7919) % 13) as f64;
            inst.ok(
                inst.set_real(
                    &[
                        ctrl::vr::POSITION_MEASURED,
                        ctrl::vr::REFERENCE_POSITION,
                        ctrl::vr::REFERENCE_VELOCITY,
                        ctrl::vr::REFERENCE_ACCELERATION,
                    ],
                    &[p, r, v, -0.25 * (-5.0 * t).exp()],
                ),
                "set inputs",
            );
        }
    }
}

/// Steps `from..to` of a standard run: inputs, doStep, the outputs' bits after each step.
pub fn run_steps(inst: &Inst, from: usize, to: usize) -> Vec<Vec<u64>> {
    let mut out = Vec::with_capacity(to - from);
    for k in from..to {
        drive(inst, k);
        let s = inst.do_step(k as f64 * H, H);
        inst.ok(s, &format!("fmi2DoStep step {k}"));
        out.push(inst.outputs_bits());
    }
    out
}

/// A complete normal run from the Instantiated state: the controller's algorithm set to
/// the instance's (PID unless chosen), setup, init, `n` steps, terminate. Returns the
/// initial outputs and those after each step.
pub fn normal_run(inst: &Inst, n: usize) -> Vec<Vec<u64>> {
    inst.reapply();
    inst.init(0.0, Some(n as f64 * H + 1.0));
    let mut out = vec![inst.outputs_bits()];
    out.extend(run_steps(inst, 0, n));
    inst.ok(inst.terminate(), "fmi2Terminate");
    out
}

/// First index where two runs differ.
pub fn first_difference(a: &[Vec<u64>], b: &[Vec<u64>]) -> Option<usize> {
    if a.len() != b.len() {
        return Some(a.len().min(b.len()));
    }
    a.iter().zip(b).position(|(x, y)| x != y)
}

/// A `file://` URI for a directory, with the path percent-escaped.
pub fn file_uri(dir: &Path) -> String {
    const SET: &percent_encoding::AsciiSet = &percent_encoding::CONTROLS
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
    format!("file://{}", percent_encoding::utf8_percent_encode(&dir.to_string_lossy(), SET))
}
