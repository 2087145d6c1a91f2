//! The exported FMI 2.0 functions (Co-Simulation, and Model Exchange for the models with
//! continuous states) and the boundary helpers the FMI 3.0 functions share.
//!
//! Every function goes through [`call`]: it catches panics (none may cross the boundary),
//! checks the instance pointer, checks the state against the function's mask, turns the
//! C arrays into slices (a NULL array with n > 0 is refused, n = 0 needs no array), and
//! converts a refusal into its status and a logged message. Output arguments are written
//! only when the call succeeds.
//!
//! The success path costs about a function call: the boundary tests the pointer, the magic
//! word, the version recorded in the handle and the state mask; a refusal's message is
//! built in cold functions only when a check fails; nothing is allocated or formatted
//! (benches/callgrind.sh counts the instructions per call).
//!
//! The instance and FMU-state handles, their registries, the boundary and the argument
//! helpers are shared with the FMI 3.0 functions (`crate::fmi3::api`): a handle records
//! the version that created it, and each version's functions refuse the other's instances.

#![allow(unsafe_code, non_snake_case, clippy::missing_safety_doc)]

use super::instance::{mask, CallResult, Component, Refusal};
use super::logger::{Category, Logger};
use super::resources::{resource_dir, StartValues, START_VALUES_FILE};
use super::types::*;
use crate::description::{FmiVersion, ModelMeta};
use std::any::Any;
use std::collections::BTreeSet;
use std::ffi::{CStr, CString};
use std::os::raw::{c_char, c_int};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;
use std::ptr;
use std::sync::{Mutex, MutexGuard};

pub(crate) const LIVE: u64 = 0x5746_4d55_4c49_5645; // "WFMULIVE"
pub(crate) const DEAD: u64 = 0x5746_4d55_4445_4144; // "WFMUDEAD"
const STATE_LIVE: u64 = 0x5746_4d55_5354_4154; // "WFMUSTAT"

pub(crate) struct Handle {
    pub(crate) magic: u64,
    /// The FMI version of the instance (`component.version()`, read once).
    version: FmiVersion,
    pub(crate) component: Box<dyn Component>,
}

pub(crate) struct StateHandle {
    magic: u64,
    guid: &'static str,
    snapshot: Box<dyn Any + Send>,
}

/// Addresses of the live instances. `fmi2FreeInstance` looks a pointer up here before it
/// touches it, so a second `fmi2FreeInstance` of the same pointer is a no-op that reads no
/// freed memory. (The other functions only check the magic word: a set lookup on every
/// call would cost more than the call itself.)
pub(crate) static INSTANCES: Mutex<BTreeSet<usize>> = Mutex::new(BTreeSet::new());
/// Addresses of the live FMU states: every FMU-state function looks a state up here before
/// it touches it, so a state freed before (through another copy of the pointer) is refused
/// with a message instead of being read or freed twice.
static STATES: Mutex<BTreeSet<usize>> = Mutex::new(BTreeSet::new());

pub(crate) fn registry(set: &'static Mutex<BTreeSet<usize>>) -> MutexGuard<'static, BTreeSet<usize>> {
    // Nothing panics while the lock is held; a poisoned set is still consistent.
    set.lock().unwrap_or_else(|e| e.into_inner())
}

/// The instance behind `c`, if `c` is one of ours and alive (best effort: a pointer that
/// was never an instance or was freed cannot always be recognised).
pub(crate) unsafe fn handle<'a>(c: fmi2Component) -> Option<&'a mut Handle> {
    let h = c as *mut Handle;
    if h.is_null() || (h as usize) % std::mem::align_of::<Handle>() != 0 {
        return None;
    }
    // SAFETY: non-NULL and aligned; the host promises it came from fmi2Instantiate.
    let h = unsafe { &mut *h };
    (h.magic == LIVE).then_some(h)
}

pub(crate) fn status_of(r: CallResult, logger: &Logger) -> fmi2Status {
    match r {
        Ok(false) => fmi2Status::fmi2OK,
        Ok(true) => fmi2Status::fmi2Warning,
        Err(Refusal { status, message }) => {
            logger.log(
                if status >= fmi2Status::fmi2Error { Category::Error } else { Category::Warning },
                &message,
            );
            status
        }
    }
}

pub(crate) fn panic_text(p: &(dyn Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// The boundary of every FMI 2.0 function that takes an instance.
fn call(
    c: fmi2Component,
    function: &'static str,
    allowed: mask::Mask,
    f: impl FnOnce(&mut dyn Component) -> CallResult,
) -> fmi2Status {
    call_as(c, FmiVersion::V2, function, allowed, f)
}

/// The boundary of every function of FMI `version` that takes an instance: refuses an
/// instance of the other version, checks the state, runs `f` catching panics, logs a
/// refusal. An FMI 3.0 instance enters Terminated when a call fails (FMI 3.0, 2.3.1).
///
/// The success path makes no call but `f`'s and the state test (`Component::allows`,
/// left out for [`mask::ANY`], which every state is in); the status is decided inside the
/// unwind guard, so that only the status (not the call's result) leaves it.
#[inline]
pub(crate) fn call_as(
    c: fmi2Component,
    version: FmiVersion,
    function: &'static str,
    allowed: mask::Mask,
    f: impl FnOnce(&mut dyn Component) -> CallResult,
) -> fmi2Status {
    // SAFETY: see `handle`.
    let Some(h) = (unsafe { handle(c) }) else { return fmi2Status::fmi2Error };
    let own = h.version == version;
    let component: &mut dyn Component = &mut *h.component;
    let result = catch_unwind(AssertUnwindSafe(|| {
        let result = if !own {
            Err(other_version(function, component))
        } else if allowed != mask::ANY && !component.allows(allowed) {
            Err(component.state_refusal(function, allowed))
        } else {
            f(component)
        };
        match result {
            Ok(false) => fmi2Status::fmi2OK,
            Ok(true) => fmi2Status::fmi2Warning,
            Err(refusal) => refused_status(component, own, refusal),
        }
    }));
    match result {
        Ok(status) => status,
        Err(p) => panicked_status(h, own, function, p),
    }
}

/// The refusal of a call on an instance of the other FMI version.
#[cold]
fn other_version(function: &str, component: &dyn Component) -> Refusal {
    let other = component.version();
    Refusal::error(format!(
        "{function}: this instance was created by the FMI {} interface ({}...); use its {} functions",
        other.text(),
        match other {
            FmiVersion::V2 => "fmi2Instantiate",
            FmiVersion::V3 if component.is_model_exchange() => "fmi3InstantiateModelExchange",
            FmiVersion::V3 => "fmi3InstantiateCoSimulation",
        },
        other.prefix()
    ))
}

/// The status of a refused call, logged; an instance of the calling version (`own`) that
/// failed enters Terminated when its version says so.
#[cold]
#[inline(never)]
fn refused_status(component: &mut dyn Component, own: bool, refusal: Refusal) -> fmi2Status {
    let status = status_of(Err(refusal), component.logger());
    if status >= fmi2Status::fmi2Error && own {
        component.enter_terminated();
    }
    status
}

/// The status of a call that panicked, logged; the instance of the calling version
/// (`own`) enters Terminated when its version says so.
#[cold]
#[inline(never)]
fn panicked_status(h: &mut Handle, own: bool, function: &str, p: Box<dyn Any + Send>) -> fmi2Status {
    let msg = format!("{function}: internal error ({}); please report it", panic_text(&*p));
    h.component.logger().log(Category::Error, &msg);
    if own {
        h.component.enter_terminated();
    }
    fmi2Status::fmi2Error
}

#[inline]
pub(crate) unsafe fn slice<'a, T>(
    p: *const T,
    n: usize,
    function: &str,
    what: &str,
) -> Result<&'a [T], Refusal> {
    if n == 0 {
        Ok(&[])
    } else if p.is_null() {
        Err(null_array(function, what, n))
    } else {
        // SAFETY: the host promises `n` valid elements at `p`.
        Ok(unsafe { std::slice::from_raw_parts(p, n) })
    }
}

#[inline]
pub(crate) unsafe fn slice_mut<'a, T>(
    p: *mut T,
    n: usize,
    function: &str,
    what: &str,
) -> Result<&'a mut [T], Refusal> {
    if n == 0 {
        Ok(&mut [])
    } else if p.is_null() {
        Err(null_array(function, what, n))
    } else {
        // SAFETY: the host promises `n` writable elements at `p`.
        Ok(unsafe { std::slice::from_raw_parts_mut(p, n) })
    }
}

/// The refusal of a NULL array with `n` > 0 values announced.
#[cold]
#[inline(never)]
fn null_array(function: &str, what: &str, n: usize) -> Refusal {
    Refusal::error(format!("{function}: {what} is NULL but {n} values were announced"))
}

/// A C string argument: `Ok(None)` for NULL, `Err` when it is not UTF-8.
pub(crate) unsafe fn c_str<'a>(p: fmi2String, what: &str) -> Result<Option<&'a str>, String> {
    if p.is_null() {
        Ok(None)
    } else {
        // SAFETY: non-NULL, and the host promises a NUL-terminated string.
        unsafe { CStr::from_ptr(p) }.to_str().map(Some).map_err(|_| format!("{what} is not valid UTF-8"))
    }
}

pub(crate) fn null(function: &str, what: &str) -> Refusal {
    Refusal::error(format!("{function}: {what} is NULL"))
}

// ---------------------------------------------------------------- inquiry

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: fmi2Component,
    loggingOn: fmi2Boolean,
    nCategories: usize,
    categories: *const fmi2String,
) -> fmi2Status {
    call(c, "fmi2SetDebugLogging", mask::ANY, |inst| {
        let f = "fmi2SetDebugLogging";
        // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
        let cats = unsafe { slice(categories, nCategories, f, "categories[]")? };
        let mut names = Vec::with_capacity(cats.len());
        for (i, &p) in cats.iter().enumerate() {
            let what = format!("categories[{i}]");
            // SAFETY: the standard makes the caller pass NULL or a NUL-terminated string that outlives the call; `c_str` checks NULL.
            let name = unsafe { c_str(p, &what) }.map_err(|e| Refusal::error(format!("{f}: {e}")))?;
            names.push(name.ok_or_else(|| null(f, &what))?);
        }
        inst.logger_mut()
            .set_debug_logging(loggingOn != FMI2_FALSE, &names)
            .map_err(|e| Refusal::error(format!("{f}: {e}")))?;
        Ok(false)
    })
}

// ---------------------------------------------------------------- life cycle

/// The start values in the resource folder `dir` (the compiled ones without a folder or
/// without the file).
pub(crate) fn start_values(
    meta: &ModelMeta,
    dir: Option<&Path>,
    logger: &Logger,
) -> Result<StartValues, String> {
    let Some(dir) = dir else {
        logger.log(Category::Events, "no resource location: using the compiled start values");
        return Ok(StartValues::default());
    };
    let file = dir.join(START_VALUES_FILE);
    match std::fs::read_to_string(&file) {
        Ok(text) => StartValues::parse(meta, &text).map_err(|e| format!("{}: {e}", file.display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            logger.log(
                Category::Events,
                &format!("{} not found: using the compiled start values", file.display()),
            );
            Ok(StartValues::default())
        }
        Err(e) => Err(format!("cannot read {}: {e}", file.display())),
    }
}

/// A new instance of the model `meta` serving FMI `version`: Model Exchange when `me`.
pub(crate) fn create_instance_of(
    meta: &ModelMeta,
    logger: Logger,
    start: &StartValues,
    version: FmiVersion,
    me: bool,
) -> Result<Box<dyn Component>, String> {
    let registration = super::registry::by_identifier(meta.model_identifier)
        .ok_or_else(|| format!("{} is not a model of this binary", meta.model_identifier))?;
    (registration.create)(logger, start, version, me)
}

/// Boxes an instance into a registered handle.
pub(crate) fn register(component: Box<dyn Component>) -> fmi2Component {
    let c = Box::into_raw(Box::new(Handle { magic: LIVE, version: component.version(), component }));
    registry(&INSTANCES).insert(c as usize);
    c as fmi2Component
}

/// Frees a handle made by [`register`]; a pointer freed before or never ours is ignored.
pub(crate) unsafe fn unregister(c: fmi2Component) {
    // Freed before (or never ours): do not touch it.
    if !registry(&INSTANCES).remove(&(c as usize)) {
        return;
    }
    // SAFETY: see `handle`.
    if unsafe { handle(c) }.is_none() {
        return;
    }
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: a live handle created by Box::into_raw in `register`.
        let mut h = unsafe { Box::from_raw(c as *mut Handle) };
        h.magic = DEAD;
        h.component.logger().log(Category::Events, "freed");
        drop(h);
    }));
}

fn instantiate(
    instance_name: fmi2String,
    fmu_type: c_int,
    guid: fmi2String,
    resources: fmi2String,
    functions: &fmi2CallbackFunctions,
    logging_on: bool,
) -> Option<Box<dyn Component>> {
    // SAFETY: the standard makes the caller pass NULL or a NUL-terminated string that outlives the call; `c_str` checks NULL.
    let name_arg = unsafe { c_str(instance_name, "instanceName") };
    let name = name_arg.clone().ok().flatten().unwrap_or("");
    let logger = Logger::new(
        functions.logger,
        functions.componentEnvironment,
        CString::new(if name.is_empty() { "?" } else { name }).unwrap_or_default(),
        logging_on,
    );
    let fail = |msg: String| {
        logger.log(Category::Error, &format!("fmi2Instantiate: {msg}"));
        None
    };
    if let Err(e) = name_arg {
        return fail(e);
    }
    if name.is_empty() {
        return fail("instanceName is NULL or empty; expected a non-empty name".into());
    }
    if fmu_type != FMI2_CO_SIMULATION && fmu_type != FMI2_MODEL_EXCHANGE {
        return fail(format!(
            "fmuType = {fmu_type}; expected fmi2ModelExchange ({FMI2_MODEL_EXCHANGE}) or fmi2CoSimulation ({FMI2_CO_SIMULATION})"
        ));
    }
    // SAFETY: the standard makes the caller pass NULL or a NUL-terminated string that outlives the call; `c_str` checks NULL.
    let guid = match unsafe { c_str(guid, "fmuGUID") } {
        Ok(Some(g)) => g,
        Ok(None) => return fail("fmuGUID is NULL".into()),
        Err(e) => return fail(e),
    };
    let Some(meta) = ModelMeta::by_guid(guid) else {
        let known: Vec<String> =
            ModelMeta::all().iter().map(|m| format!("{} {}", m.model_identifier, m.guid)).collect();
        return fail(format!("fmuGUID {guid} is not one of this binary's models ({})", known.join("; ")));
    };
    // SAFETY: the standard makes the caller pass NULL or a NUL-terminated string that outlives the call; `c_str` checks NULL.
    let location = match unsafe { c_str(resources, "fmuResourceLocation") } {
        Ok(l) => l,
        Err(e) => return fail(e),
    };
    let dir = match location {
        None | Some("") => None,
        Some(uri) => match resource_dir(uri) {
            Ok(d) => Some(d),
            Err(e) => return fail(e),
        },
    };
    let start = match start_values(meta, dir.as_deref(), &logger) {
        Ok(s) => s,
        Err(e) => return fail(e),
    };
    let id = meta.model_identifier;
    if fmu_type == FMI2_MODEL_EXCHANGE && meta.states.is_empty() {
        return fail(format!(
            "fmuType = fmi2ModelExchange ({FMI2_MODEL_EXCHANGE}); {id} supports only Co-Simulation (fmi2CoSimulation = {FMI2_CO_SIMULATION})"
        ));
    }
    let created = create_instance_of(meta, logger, &start, FmiVersion::V2, fmu_type == FMI2_MODEL_EXCHANGE);
    match created {
        Ok(c) => {
            c.logger().log(Category::Events, &format!("instantiated {id}"));
            Some(c)
        }
        Err(e) => {
            // The logger moved into the failed instance; report through a fresh one.
            let l = Logger::new(
                functions.logger,
                functions.componentEnvironment,
                CString::new(name).unwrap_or_default(),
                true,
            );
            l.log(Category::Error, &format!("fmi2Instantiate: {e}"));
            None
        }
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instanceName: fmi2String,
    fmuType: c_int,
    fmuGUID: fmi2String,
    fmuResourceLocation: fmi2String,
    functions: *const fmi2CallbackFunctions,
    _visible: fmi2Boolean,
    loggingOn: fmi2Boolean,
) -> fmi2Component {
    if functions.is_null() {
        return ptr::null_mut();
    }
    // SAFETY: non-NULL; the host promises a valid fmi2CallbackFunctions.
    let functions = unsafe { *functions };
    let r = catch_unwind(AssertUnwindSafe(|| {
        instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, &functions, loggingOn != FMI2_FALSE)
    }));
    match r {
        Ok(Some(component)) => register(component),
        Ok(None) => ptr::null_mut(),
        Err(p) => {
            let text = format!("fmi2Instantiate: internal error ({}); please report it", panic_text(&*p));
            let _ = catch_unwind(AssertUnwindSafe(|| {
                let logger = Logger::new(functions.logger, functions.componentEnvironment, c"?".into(), true);
                logger.log(Category::Error, &text);
            }));
            ptr::null_mut()
        }
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: fmi2Component) {
    // SAFETY: `unregister` touches only registered handles.
    unsafe { unregister(c) }
}

#[no_mangle]
pub extern "C" fn fmi2SetupExperiment(
    c: fmi2Component,
    toleranceDefined: fmi2Boolean,
    tolerance: fmi2Real,
    startTime: fmi2Real,
    stopTimeDefined: fmi2Boolean,
    stopTime: fmi2Real,
) -> fmi2Status {
    call(c, "fmi2SetupExperiment", mask::SETUP_EXPERIMENT, |i| {
        i.setup_experiment(
            (toleranceDefined != FMI2_FALSE).then_some(tolerance),
            startTime,
            (stopTimeDefined != FMI2_FALSE).then_some(stopTime),
        )
    })
}

#[no_mangle]
pub extern "C" fn fmi2EnterInitializationMode(c: fmi2Component) -> fmi2Status {
    call(c, "fmi2EnterInitializationMode", mask::ENTER_INIT, |i| i.enter_initialization_mode())
}

#[no_mangle]
pub extern "C" fn fmi2ExitInitializationMode(c: fmi2Component) -> fmi2Status {
    call(c, "fmi2ExitInitializationMode", mask::EXIT_INIT, |i| i.exit_initialization_mode())
}

#[no_mangle]
pub extern "C" fn fmi2Terminate(c: fmi2Component) -> fmi2Status {
    call(c, "fmi2Terminate", mask::TERMINATE, |i| i.terminate())
}

#[no_mangle]
pub extern "C" fn fmi2Reset(c: fmi2Component) -> fmi2Status {
    call(c, "fmi2Reset", mask::RESET, |i| i.reset())
}

// ---------------------------------------------------------------- values

macro_rules! getter {
    ($name:ident, $t:ty, $method:ident) => {
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            c: fmi2Component,
            vr: *const fmi2ValueReference,
            nvr: usize,
            value: *mut $t,
        ) -> fmi2Status {
            call(c, stringify!($name), mask::GET, |i| {
                let f = stringify!($name);
                // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
                let vr = unsafe { slice(vr, nvr, f, "vr[]")? };
                // SAFETY: the FMI standard makes the caller pass a writable array of at least this length, not aliased by the other arguments; NULL is refused by `slice_mut`.
                let out = unsafe { slice_mut(value, nvr, f, "value[]")? };
                i.$method(vr, out)
            })
        }
    };
}

macro_rules! setter {
    ($name:ident, $t:ty, $method:ident, $mask:expr) => {
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            c: fmi2Component,
            vr: *const fmi2ValueReference,
            nvr: usize,
            value: *const $t,
        ) -> fmi2Status {
            call(c, stringify!($name), $mask, |i| {
                let f = stringify!($name);
                // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
                let vr = unsafe { slice(vr, nvr, f, "vr[]")? };
                // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
                let values = unsafe { slice(value, nvr, f, "value[]")? };
                i.$method(vr, values)
            })
        }
    };
}

getter!(fmi2GetReal, fmi2Real, get_real);
getter!(fmi2GetInteger, fmi2Integer, get_integer);
getter!(fmi2GetBoolean, fmi2Boolean, get_boolean);
setter!(fmi2SetReal, fmi2Real, set_real, mask::SET_REAL);
setter!(fmi2SetInteger, fmi2Integer, set_integer, mask::SET_OTHER);
setter!(fmi2SetBoolean, fmi2Boolean, set_boolean, mask::SET_OTHER);

#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2String,
) -> fmi2Status {
    call(c, "fmi2GetString", mask::GET, |i| {
        let f = "fmi2GetString";
        // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
        let vr = unsafe { slice(vr, nvr, f, "vr[]")? };
        // SAFETY: the FMI standard makes the caller pass a writable array of at least this length, not aliased by the other arguments; NULL is refused by `slice_mut`.
        unsafe { slice_mut(value, nvr, f, "value[]")? };
        i.check_string_refs(f, vr)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2String,
) -> fmi2Status {
    call(c, "fmi2SetString", mask::SET_OTHER, |i| {
        let f = "fmi2SetString";
        // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
        let vr = unsafe { slice(vr, nvr, f, "vr[]")? };
        // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
        unsafe { slice(value, nvr, f, "value[]")? };
        i.check_string_refs(f, vr)
    })
}

// ---------------------------------------------------------------- FMU state

/// The live FMU state behind `s`, taken from the model with `guid`.
pub(crate) unsafe fn state_handle_as<'a>(
    s: fmi2FMUstate,
    version: FmiVersion,
    function: &str,
    guid: &str,
) -> Result<&'a mut StateHandle, Refusal> {
    let (get, deserialize) = match version {
        FmiVersion::V2 => ("fmi2GetFMUstate", "fmi2DeSerializeFMUstate"),
        FmiVersion::V3 => ("fmi3GetFMUState", "fmi3DeserializeFMUState"),
    };
    let p = s as *mut StateHandle;
    if p.is_null() {
        return Err(null(function, "FMUstate"));
    }
    if !registry(&STATES).contains(&(p as usize)) {
        return Err(Refusal::error(format!(
            "{function}: FMUstate is not a live state of this FMU (freed already, or never returned by {get} or {deserialize})"
        )));
    }
    // SAFETY: a live state created by `put_state` (registered there, unregistered when freed).
    let h = unsafe { &mut *p };
    if h.magic != STATE_LIVE {
        return Err(Refusal::error(format!("{function}: FMUstate is not a live state of this FMU (freed?)")));
    }
    if h.guid != guid {
        return Err(Refusal::error(format!(
            "{function}: FMUstate was taken from the model with GUID {}; this instance is {guid}",
            h.guid
        )));
    }
    Ok(h)
}

/// Stores `snapshot` in `*out`: a new state when `*out` is NULL, else in place (FMI
/// `version` names the functions in messages).
pub(crate) unsafe fn put_state_as(
    out: *mut fmi2FMUstate,
    version: FmiVersion,
    guid: &'static str,
    snapshot: Box<dyn Any + Send>,
    function: &str,
) -> CallResult {
    // SAFETY: `out` was checked to be non-NULL by the caller.
    let current = unsafe { *out };
    if current.is_null() {
        let h = Box::into_raw(Box::new(StateHandle { magic: STATE_LIVE, guid, snapshot }));
        registry(&STATES).insert(h as usize);
        // SAFETY: `out` was checked non-NULL above; the standard makes it point to writable storage of its type.
        unsafe { *out = h as fmi2FMUstate };
    } else {
        // SAFETY: `state_handle_as` looks the pointer up in the registry of live states before it reads the handle.
        let h = unsafe { state_handle_as(current, version, function, guid)? };
        h.snapshot = snapshot;
    }
    Ok(false)
}

/// The FMU-state functions of both versions, on an instance that passed the boundary.
/// `names` are the version's function names: get, set, free, size, serialize, deserialize.
pub(crate) mod fmu_state {
    use super::*;

    fn f(version: FmiVersion, fmi2: &'static str) -> &'static str {
        crate::fmi2::instance::function_name(version, fmi2)
    }

    pub(crate) unsafe fn get(
        i: &mut dyn Component,
        version: FmiVersion,
        out: *mut fmi2FMUstate,
    ) -> CallResult {
        let name = f(version, "fmi2GetFMUstate");
        if out.is_null() {
            return Err(null(name, if version == FmiVersion::V2 { "FMUstate" } else { "FMUState" }));
        }
        let snap = i.snapshot();
        // SAFETY: the output pointer was checked non-NULL; `put_state_as` writes only a handle it created or found in the registry.
        unsafe { put_state_as(out, version, i.meta().guid, snap, name) }
    }

    pub(crate) unsafe fn set(i: &mut dyn Component, version: FmiVersion, state: fmi2FMUstate) -> CallResult {
        let name = f(version, "fmi2SetFMUstate");
        // SAFETY: `state_handle_as` looks the pointer up in the registry of live states before it reads the handle.
        let h = unsafe { state_handle_as(state, version, name, i.meta().guid)? };
        i.restore(&*h.snapshot)
    }

    pub(crate) unsafe fn free(
        i: &mut dyn Component,
        version: FmiVersion,
        name: &'static str,
        state: *mut fmi2FMUstate,
    ) -> CallResult {
        let what = if version == FmiVersion::V2 { "FMUstate" } else { "FMUState" };
        if state.is_null() {
            return Err(null(name, what));
        }
        // SAFETY: `state` was checked non-NULL above and points to the caller's value.
        let s = unsafe { *state };
        if s.is_null() {
            return Ok(false);
        }
        // SAFETY: `state_handle_as` looks the pointer up in the registry of live states before it reads the handle.
        let h = unsafe { state_handle_as(s, version, name, i.meta().guid)? };
        if !registry(&STATES).remove(&(s as usize)) {
            return Err(Refusal::error(format!("{name}: {what} was freed already")));
        }
        h.magic = DEAD;
        // SAFETY: a live state created by Box::into_raw in put_state_as.
        drop(unsafe { Box::from_raw(h as *mut StateHandle) });
        // SAFETY: `state` was checked non-NULL above and points to the caller's FMU-state pointer.
        unsafe { *state = ptr::null_mut() };
        Ok(false)
    }

    pub(crate) unsafe fn size(
        i: &mut dyn Component,
        version: FmiVersion,
        name: &'static str,
        state: fmi2FMUstate,
        size: *mut usize,
    ) -> CallResult {
        if size.is_null() {
            return Err(null(name, "size"));
        }
        // SAFETY: `state_handle_as` looks the pointer up in the registry of live states before it reads the handle.
        let h = unsafe { state_handle_as(state, version, name, i.meta().guid)? };
        let bytes = i.serialize(&*h.snapshot)?;
        // SAFETY: `size` was checked non-NULL above; the standard makes it point to a writable size_t.
        unsafe { *size = bytes.len() };
        Ok(false)
    }

    pub(crate) unsafe fn serialize(
        i: &mut dyn Component,
        version: FmiVersion,
        name: &'static str,
        size_function: &str,
        state: fmi2FMUstate,
        out: *mut u8,
        size: usize,
    ) -> CallResult {
        if out.is_null() {
            return Err(null(name, "serializedState"));
        }
        // SAFETY: `state_handle_as` looks the pointer up in the registry of live states before it reads the handle.
        let h = unsafe { state_handle_as(state, version, name, i.meta().guid)? };
        let bytes = i.serialize(&*h.snapshot)?;
        if size < bytes.len() {
            return Err(Refusal::error(format!(
                "{name}: the buffer holds {size} bytes; the state needs {} (ask {size_function})",
                bytes.len()
            )));
        }
        // SAFETY: the FMI standard makes the caller pass a writable array of at least this length, not aliased by the other arguments; NULL is refused by `slice_mut`.
        let out = unsafe { slice_mut(out, bytes.len(), name, "serializedState")? };
        out.copy_from_slice(&bytes);
        Ok(false)
    }

    pub(crate) unsafe fn deserialize(
        i: &mut dyn Component,
        version: FmiVersion,
        bytes: *const u8,
        size: usize,
        state: *mut fmi2FMUstate,
    ) -> CallResult {
        let name = f(version, "fmi2DeSerializeFMUstate");
        if bytes.is_null() {
            return Err(null(name, "serializedState"));
        }
        if state.is_null() {
            return Err(null(name, if version == FmiVersion::V2 { "FMUstate" } else { "FMUState" }));
        }
        // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
        let bytes = unsafe { slice(bytes, size, name, "serializedState")? };
        let snap = i.deserialize(bytes)?;
        // SAFETY: the output pointer was checked non-NULL; `put_state_as` writes only a handle it created or found in the registry.
        unsafe { put_state_as(state, version, i.meta().guid, snap, name) }
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: fmi2Component, FMUstate: *mut fmi2FMUstate) -> fmi2Status {
    // SAFETY: the FMU-state functions check every pointer (NULL, and the handle against the registry of live states) before they read or write through it.
    call(c, "fmi2GetFMUstate", mask::FMU_STATE, |i| unsafe { fmu_state::get(i, FmiVersion::V2, FMUstate) })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: fmi2Component, FMUstate: fmi2FMUstate) -> fmi2Status {
    // SAFETY: the FMU-state functions check every pointer (NULL, and the handle against the registry of live states) before they read or write through it.
    call(c, "fmi2SetFMUstate", mask::FMU_STATE, |i| unsafe { fmu_state::set(i, FmiVersion::V2, FMUstate) })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: fmi2Component, FMUstate: *mut fmi2FMUstate) -> fmi2Status {
    // SAFETY: the FMU-state functions check every pointer (NULL, and the handle against the registry of live states) before they read or write through it.
    call(c, "fmi2FreeFMUstate", mask::FMU_STATE, |i| unsafe {
        fmu_state::free(i, FmiVersion::V2, "fmi2FreeFMUstate", FMUstate)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: fmi2Component,
    FMUstate: fmi2FMUstate,
    size: *mut usize,
) -> fmi2Status {
    // SAFETY: the FMU-state functions check every pointer (NULL, and the handle against the registry of live states) before they read or write through it.
    call(c, "fmi2SerializedFMUstateSize", mask::FMU_STATE, |i| unsafe {
        fmu_state::size(i, FmiVersion::V2, "fmi2SerializedFMUstateSize", FMUstate, size)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: fmi2Component,
    FMUstate: fmi2FMUstate,
    serializedState: *mut fmi2Byte,
    size: usize,
) -> fmi2Status {
    // SAFETY: the FMU-state functions check every pointer (NULL, and the handle against the registry of live states) before they read or write through it.
    call(c, "fmi2SerializeFMUstate", mask::FMU_STATE, |i| unsafe {
        fmu_state::serialize(
            i,
            FmiVersion::V2,
            "fmi2SerializeFMUstate",
            "fmi2SerializedFMUstateSize",
            FMUstate,
            serializedState as *mut u8,
            size,
        )
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: fmi2Component,
    serializedState: *const fmi2Byte,
    size: usize,
    FMUstate: *mut fmi2FMUstate,
) -> fmi2Status {
    // SAFETY: the FMU-state functions check every pointer (NULL, and the handle against the registry of live states) before they read or write through it.
    call(c, "fmi2DeSerializeFMUstate", mask::FMU_STATE, |i| unsafe {
        fmu_state::deserialize(i, FmiVersion::V2, serializedState as *const u8, size, FMUstate)
    })
}

// ---------------------------------------------------------------- derivatives

#[no_mangle]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: fmi2Component,
    vUnknown_ref: *const fmi2ValueReference,
    nUnknown: usize,
    vKnown_ref: *const fmi2ValueReference,
    nKnown: usize,
    dvKnown: *const fmi2Real,
    dvUnknown: *mut fmi2Real,
) -> fmi2Status {
    call(c, "fmi2GetDirectionalDerivative", mask::DIRECTIONAL_DERIVATIVE, |i| {
        let f = "fmi2GetDirectionalDerivative";
        // SAFETY: `slice` and `slice_mut` only check and borrow the caller's arrays of the stated lengths (the standard's contract); NULL with a non-zero length is refused.
        let (unknowns, knowns, seed, out) = unsafe {
            (
                slice(vUnknown_ref, nUnknown, f, "vUnknown_ref[]")?,
                slice(vKnown_ref, nKnown, f, "vKnown_ref[]")?,
                slice(dvKnown, nKnown, f, "dvKnown[]")?,
                slice_mut(dvUnknown, nUnknown, f, "dvUnknown[]")?,
            )
        };
        i.directional_derivative(f, unknowns, knowns, seed, out)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    order: *const fmi2Integer,
    value: *const fmi2Real,
) -> fmi2Status {
    call(c, "fmi2SetRealInputDerivatives", mask::INPUT_DERIVATIVES, |_| {
        let f = "fmi2SetRealInputDerivatives";
        // SAFETY: `slice` and `slice_mut` only check and borrow the caller's arrays of the stated lengths (the standard's contract); NULL with a non-zero length is refused.
        unsafe {
            slice(vr, nvr, f, "vr[]")?;
            slice(order, nvr, f, "order[]")?;
            slice(value, nvr, f, "value[]")?;
        }
        Err(Refusal::error(format!(
            "{f}: this FMU cannot interpolate inputs (canInterpolateInputs=\"false\"); inputs are held over each step"
        )))
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    order: *const fmi2Integer,
    value: *mut fmi2Real,
) -> fmi2Status {
    call(c, "fmi2GetRealOutputDerivatives", mask::OUTPUT_DERIVATIVES, |_| {
        let f = "fmi2GetRealOutputDerivatives";
        // SAFETY: `slice` and `slice_mut` only check and borrow the caller's arrays of the stated lengths (the standard's contract); NULL with a non-zero length is refused.
        unsafe {
            slice(vr, nvr, f, "vr[]")?;
            slice(order, nvr, f, "order[]")?;
            slice_mut(value, nvr, f, "value[]")?;
        }
        Err(Refusal::error(format!(
            "{f}: this FMU provides no output derivatives (maxOutputDerivativeOrder=\"0\")"
        )))
    })
}

// ---------------------------------------------------------------- stepping

#[no_mangle]
pub extern "C" fn fmi2DoStep(
    c: fmi2Component,
    currentCommunicationPoint: fmi2Real,
    communicationStepSize: fmi2Real,
    _noSetFMUStatePriorToCurrentPoint: fmi2Boolean,
) -> fmi2Status {
    // The call is logged (category Calls) by `do_step`.
    call(c, "fmi2DoStep", mask::DO_STEP, |i| {
        i.do_step(currentCommunicationPoint, communicationStepSize).map(|(warned, _)| warned)
    })
}

#[no_mangle]
pub extern "C" fn fmi2CancelStep(c: fmi2Component) -> fmi2Status {
    // Never allowed: doStep is synchronous (canRunAsynchronuously="false"), so no step is
    // ever in progress; the mask check refuses it with a message.
    call(c, "fmi2CancelStep", mask::CANCEL_STEP, |_| Ok(false))
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(c: fmi2Component, s: c_int, value: *mut fmi2Status) -> fmi2Status {
    call(c, "fmi2GetStatus", mask::STATUS, |_| {
        if value.is_null() {
            return Err(null("fmi2GetStatus", "value"));
        }
        Err(Refusal::discard(format!(
            "fmi2GetStatus: status kind {s} is not available; fmi2DoStepStatus and fmi2PendingStatus only exist while an asynchronous doStep is pending, and this FMU's doStep is synchronous"
        )))
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(c: fmi2Component, s: c_int, value: *mut fmi2Real) -> fmi2Status {
    call(c, "fmi2GetRealStatus", mask::STATUS, |i| {
        if value.is_null() {
            return Err(null("fmi2GetRealStatus", "value"));
        }
        if s != FMI2_LAST_SUCCESSFUL_TIME {
            return Err(Refusal::discard(format!(
                "fmi2GetRealStatus: status kind {s} has no Real value; expected fmi2LastSuccessfulTime ({FMI2_LAST_SUCCESSFUL_TIME})"
            )));
        }
        // SAFETY: `value` was checked non-NULL above; the standard makes it point to writable storage of its type.
        unsafe { *value = i.time() };
        Ok(false)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: fmi2Component,
    s: c_int,
    value: *mut fmi2Integer,
) -> fmi2Status {
    call(c, "fmi2GetIntegerStatus", mask::STATUS, |_| {
        if value.is_null() {
            return Err(null("fmi2GetIntegerStatus", "value"));
        }
        Err(Refusal::discard(format!(
            "fmi2GetIntegerStatus: status kind {s} has no Integer value in FMI 2.0"
        )))
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: fmi2Component,
    s: c_int,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    call(c, "fmi2GetBooleanStatus", mask::STATUS, |_| {
        if value.is_null() {
            return Err(null("fmi2GetBooleanStatus", "value"));
        }
        if s != FMI2_TERMINATED {
            return Err(Refusal::discard(format!(
                "fmi2GetBooleanStatus: status kind {s} has no Boolean value; expected fmi2Terminated ({FMI2_TERMINATED})"
            )));
        }
        // The slave never asks the master to end the simulation.
        // SAFETY: `value` was checked non-NULL above; the standard makes it point to writable storage of its type.
        unsafe { *value = FMI2_FALSE };
        Ok(false)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: fmi2Component,
    s: c_int,
    value: *mut fmi2String,
) -> fmi2Status {
    call(c, "fmi2GetStringStatus", mask::STATUS, |_| {
        if value.is_null() {
            return Err(null("fmi2GetStringStatus", "value"));
        }
        Err(Refusal::discard(format!(
            "fmi2GetStringStatus: status kind {s} is not available; fmi2PendingStatus only exists while an asynchronous doStep is pending"
        )))
    })
}

// ---------------------------------------------------------------- Model Exchange

#[no_mangle]
pub extern "C" fn fmi2SetTime(c: fmi2Component, time: fmi2Real) -> fmi2Status {
    call(c, "fmi2SetTime", mask::SET_TIME, |i| i.set_time(time))
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetContinuousStates(
    c: fmi2Component,
    x: *const fmi2Real,
    nx: usize,
) -> fmi2Status {
    call(c, "fmi2SetContinuousStates", mask::SET_CONTINUOUS_STATES, |i| {
        let f = "fmi2SetContinuousStates";
        if x.is_null() {
            return Err(null(f, "x[]"));
        }
        // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
        let x = unsafe { slice(x, nx, f, "x[]")? };
        i.set_continuous_states(x)
    })
}

/// The output array of a Model Exchange function: `nx` values at `p`, refused when NULL.
unsafe fn states_out<'a>(
    p: *mut fmi2Real,
    n: usize,
    function: &str,
    what: &str,
) -> Result<&'a mut [f64], Refusal> {
    if p.is_null() {
        return Err(null(function, what));
    }
    // SAFETY: the FMI standard makes the caller pass a writable array of at least this length, not aliased by the other arguments; NULL is refused by `slice_mut`.
    unsafe { slice_mut(p, n, function, what) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetContinuousStates(
    c: fmi2Component,
    x: *mut fmi2Real,
    nx: usize,
) -> fmi2Status {
    call(c, "fmi2GetContinuousStates", mask::GET_CONTINUOUS_STATES, |i| {
        // SAFETY: the standard makes the caller pass an array of nx writable values; NULL is refused by `states_out`.
        let out = unsafe { states_out(x, nx, "fmi2GetContinuousStates", "x[]")? };
        i.get_continuous_states(out)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetDerivatives(
    c: fmi2Component,
    derivatives: *mut fmi2Real,
    nx: usize,
) -> fmi2Status {
    call(c, "fmi2GetDerivatives", mask::GET_DERIVATIVES, |i| {
        // SAFETY: the standard makes the caller pass an array of nx writable values; NULL is refused by `states_out`.
        let out = unsafe { states_out(derivatives, nx, "fmi2GetDerivatives", "derivatives[]")? };
        i.get_derivatives(out)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetNominalsOfContinuousStates(
    c: fmi2Component,
    x_nominal: *mut fmi2Real,
    nx: usize,
) -> fmi2Status {
    call(c, "fmi2GetNominalsOfContinuousStates", mask::GET_NOMINALS, |i| {
        // SAFETY: the standard makes the caller pass an array of nx writable values; NULL is refused by `states_out`.
        let out = unsafe { states_out(x_nominal, nx, "fmi2GetNominalsOfContinuousStates", "x_nominal[]")? };
        i.get_nominals(out)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetEventIndicators(
    c: fmi2Component,
    eventIndicators: *mut fmi2Real,
    ni: usize,
) -> fmi2Status {
    call(c, "fmi2GetEventIndicators", mask::GET_EVENT_INDICATORS, |i| {
        // SAFETY: the FMI standard makes the caller pass a writable array of at least this length, not aliased by the other arguments; NULL is refused by `slice_mut`.
        unsafe { slice_mut(eventIndicators, ni, "fmi2GetEventIndicators", "eventIndicators[]")? };
        i.get_event_indicators(ni)
    })
}

#[no_mangle]
pub extern "C" fn fmi2EnterEventMode(c: fmi2Component) -> fmi2Status {
    call(c, "fmi2EnterEventMode", mask::ENTER_EVENT_MODE, |i| i.enter_event_mode())
}

#[no_mangle]
pub unsafe extern "C" fn fmi2NewDiscreteStates(
    c: fmi2Component,
    eventInfo: *mut fmi2EventInfo,
) -> fmi2Status {
    call(c, "fmi2NewDiscreteStates", mask::NEW_DISCRETE_STATES, |i| {
        if eventInfo.is_null() {
            return Err(null("fmi2NewDiscreteStates", "fmi2eventInfo"));
        }
        let next = i.new_discrete_states()?;
        let info = fmi2EventInfo {
            newDiscreteStatesNeeded: FMI2_FALSE,
            terminateSimulation: FMI2_FALSE,
            nominalsOfContinuousStatesChanged: FMI2_FALSE,
            valuesOfContinuousStatesChanged: FMI2_FALSE,
            nextEventTimeDefined: if next.is_some() { FMI2_TRUE } else { FMI2_FALSE },
            nextEventTime: next.unwrap_or(0.0),
        };
        // SAFETY: non-NULL; the host promises a writable fmi2EventInfo.
        unsafe { *eventInfo = info };
        Ok(false)
    })
}

#[no_mangle]
pub extern "C" fn fmi2EnterContinuousTimeMode(c: fmi2Component) -> fmi2Status {
    call(c, "fmi2EnterContinuousTimeMode", mask::ENTER_CONTINUOUS_TIME_MODE, |i| {
        i.enter_continuous_time_mode()
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2CompletedIntegratorStep(
    c: fmi2Component,
    _noSetFMUStatePriorToCurrentPoint: fmi2Boolean,
    enterEventMode: *mut fmi2Boolean,
    terminateSimulation: *mut fmi2Boolean,
) -> fmi2Status {
    call(c, "fmi2CompletedIntegratorStep", mask::COMPLETED_INTEGRATOR_STEP, |i| {
        let f = "fmi2CompletedIntegratorStep";
        if enterEventMode.is_null() {
            return Err(null(f, "enterEventMode"));
        }
        if terminateSimulation.is_null() {
            return Err(null(f, "terminateSimulation"));
        }
        i.completed_integrator_step()?;
        // No step events: the only events are the sensor's time events.
        // SAFETY: both output pointers were checked non-NULL above; the standard makes them point to writable fmi2Booleans.
        unsafe {
            *enterEventMode = FMI2_FALSE;
            *terminateSimulation = FMI2_FALSE;
        }
        Ok(false)
    })
}
