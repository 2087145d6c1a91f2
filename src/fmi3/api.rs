//! The exported FMI 3.0 functions: every function of `fmi3Functions.h`.
//!
//! Each goes through the boundary shared with FMI 2.0 (`crate::fmi2::api::call_as`): panics
//! are caught, the instance pointer and its version are checked, the state is checked
//! against the function's mask, C arrays become slices (a NULL array with a non-zero
//! length is refused), and a refusal becomes fmi3Error with a logged message, after which
//! the instance is in Terminated (FMI 3.0, section 2.3.1; fmi3Reset or fmi3SetFMUState
//! recover it). Output arguments are written only when the call succeeds.
//!
//! Implemented here: Co-Simulation, the Float64, Int32, Int64 (the Enumerations), Boolean
//! and String accessors, variable dependencies and FMU states; for the models with clocks
//! (the controller's `sample`), Co-Simulation with Event Mode (`eventModeUsed = true`),
//! Scheduled Execution, fmi3SetClock/fmi3GetClock and the clocks' timing, through the
//! instance's clocks (`crate::fmi2::instance`'s `clocks.rs`; fmi3EnterEventMode and
//! fmi3UpdateDiscreteStates are in [`super::model_exchange`], shared with Model Exchange).
//! Model Exchange (for the models with continuous states) is in [`super::model_exchange`].
//! Refused with fmi3Error and a message: the types the models do not have, Event Mode and
//! Scheduled Execution for the models without clocks, setting a constant clock's timing,
//! Configuration Mode and output derivatives. Directional and adjoint derivatives for the
//! models that declare them (`crate::fmi2::instance`'s `derivatives.rs`), refused for the
//! others.

#![allow(unsafe_code, non_snake_case, clippy::missing_safety_doc, clippy::too_many_arguments)]

use super::types::*;
use crate::description::{FmiVersion, ModelMeta};
use crate::fmi2::api::{
    c_str, call_as, create_instance_of, fmu_state, null, register, slice, slice_mut, start_values, unregister,
};
use crate::fmi2::instance::{mask, CallResult, ClockTiming, Clocking, Component, Refusal};
use crate::fmi2::logger::{Category, Logger};
use crate::fmi2::resources::StartValues;
use crate::fmi2::types::fmi2Status;
use std::ffi::CString;
use std::os::raw::c_char;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::ptr;

const V3: FmiVersion = FmiVersion::V3;

fn status(s: fmi2Status) -> fmi3Status {
    match s {
        fmi2Status::fmi2OK => fmi3Status::fmi3OK,
        fmi2Status::fmi2Warning => fmi3Status::fmi3Warning,
        fmi2Status::fmi2Discard => fmi3Status::fmi3Discard,
        fmi2Status::fmi2Error | fmi2Status::fmi2Pending => fmi3Status::fmi3Error,
        fmi2Status::fmi2Fatal => fmi3Status::fmi3Fatal,
    }
}

/// The boundary of every function that takes an instance.
pub(super) fn call(
    c: fmi3Instance,
    function: &'static str,
    allowed: mask::Mask,
    f: impl FnOnce(&mut dyn Component) -> CallResult,
) -> fmi3Status {
    status(call_as(c, V3, function, allowed, f))
}

/// A function that is never allowed for this FMU: refused with `why`.
pub(super) fn refuse(c: fmi3Instance, function: &'static str, why: &str) -> fmi3Status {
    call(c, function, mask::ANY, |_| Err(Refusal::error(format!("{function}: {why}"))))
}

/// The value array of a scalar accessor: `nValues` must equal `nValueReferences` (every
/// variable of these models is a scalar).
#[inline]
fn check_counts(function: &str, nvr: usize, n_values: usize) -> Result<(), Refusal> {
    if nvr != n_values {
        return Err(count_mismatch(function, nvr, n_values));
    }
    Ok(())
}

/// The refusal of `nValues` other than `nValueReferences`.
#[cold]
#[inline(never)]
fn count_mismatch(function: &str, nvr: usize, n_values: usize) -> Refusal {
    Refusal::error(format!(
        "{function}: nValues = {n_values} but the {nvr} value references name {nvr} scalar variables"
    ))
}

// ---------------------------------------------------------------- inquiry, logging

#[no_mangle]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetDebugLogging(
    c: fmi3Instance,
    loggingOn: fmi3Boolean,
    nCategories: usize,
    categories: *const fmi3String,
) -> fmi3Status {
    call(c, "fmi3SetDebugLogging", mask::ANY, |inst| {
        let f = "fmi3SetDebugLogging";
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
            .set_debug_logging(loggingOn != FMI3_FALSE, &names)
            .map_err(|e| Refusal::error(format!("{f}: {e}")))?;
        Ok(false)
    })
}

// ---------------------------------------------------------------- instantiation

pub(super) fn logger_for(
    name: fmi3String,
    env: fmi3InstanceEnvironment,
    log: fmi3LogMessageCallback,
    on: bool,
) -> Logger {
    // SAFETY: the standard makes the caller pass NULL or a NUL-terminated string that outlives the call; `c_str` checks NULL.
    let n = unsafe { c_str(name, "instanceName") }.ok().flatten().filter(|n| !n.is_empty()).unwrap_or("?");
    Logger::new_fmi3(log, env, CString::new(n).unwrap_or_default(), on)
}

struct CoSimulationArgs {
    name: fmi3String,
    token: fmi3String,
    resource_path: fmi3String,
    logging_on: bool,
    event_mode_used: bool,
    required_intermediate: usize,
    required_intermediate_ptr: *const fmi3ValueReference,
    env: fmi3InstanceEnvironment,
    log: fmi3LogMessageCallback,
}

/// The instance name and the model named by the instantiation token (the checks of every
/// fmi3Instantiate function).
pub(super) fn model_of<'a>(
    name: fmi3String,
    token: fmi3String,
) -> Result<(&'a str, &'static ModelMeta), String> {
    // SAFETY: NULL or a NUL-terminated string, as the host promises.
    let name = match unsafe { c_str(name, "instanceName") } {
        Ok(Some(n)) if !n.is_empty() => n,
        Ok(_) => return Err("instanceName is NULL or empty; expected a non-empty name".into()),
        Err(e) => return Err(e),
    };
    // SAFETY: as above.
    let token = match unsafe { c_str(token, "instantiationToken") } {
        Ok(Some(g)) => g,
        Ok(None) => return Err("instantiationToken is NULL".into()),
        Err(e) => return Err(e),
    };
    let Some(meta) = ModelMeta::by_guid(token) else {
        let known: Vec<String> =
            ModelMeta::all().iter().map(|m| format!("{} {}", m.model_identifier, m.guid)).collect();
        return Err(format!(
            "instantiationToken {token} is not one of this binary's models ({})",
            known.join("; ")
        ));
    };
    Ok((name, meta))
}

/// The start values of `meta` in the resource folder `resource_path` (an absolute path in
/// FMI 3.0; NULL or empty: the compiled start values).
pub(super) fn start_values_at(
    meta: &ModelMeta,
    resource_path: fmi3String,
    logger: &Logger,
) -> Result<StartValues, String> {
    // SAFETY: NULL or a NUL-terminated string, as the host promises.
    let dir = match unsafe { c_str(resource_path, "resourcePath") } {
        Ok(None) | Ok(Some("")) => None,
        Ok(Some(p)) => {
            let dir = PathBuf::from(p);
            if !dir.is_absolute() {
                return Err(format!(
                    "resourcePath {p:?} is not an absolute path; FMI 3.0 passes the absolute path of the resources folder (not a URI)"
                ));
            }
            Some(dir)
        }
        Err(e) => return Err(e),
    };
    start_values(meta, dir.as_deref(), logger)
}

/// Creates the instance of `meta` for `function` (Model Exchange when `me`), logging a
/// failure through a fresh logger (the instance's logger moved into the failed instance).
pub(super) fn create(
    function: &str,
    meta: &'static ModelMeta,
    logger: Logger,
    start: &StartValues,
    me: bool,
    (name, env, log): (&str, fmi3InstanceEnvironment, fmi3LogMessageCallback),
) -> Option<Box<dyn Component>> {
    let id = meta.model_identifier;
    match create_instance_of(meta, logger, start, V3, me) {
        Ok(c) => {
            let interface = if me { "Model Exchange" } else { "Co-Simulation" };
            c.logger().log(Category::Events, &format!("instantiated {id} (FMI 3.0 {interface})"));
            Some(c)
        }
        Err(e) => {
            let l = Logger::new_fmi3(log, env, CString::new(name).unwrap_or_default(), true);
            l.log(Category::Error, &format!("{function}: {e}"));
            None
        }
    }
}

/// The instantiation `function` of every interface: the logger, the instance name and the
/// model of the token, the interface's own checks (`check`), the start values of the
/// resource folder, then `make`; each refusal logged with the function's name.
pub(super) fn instantiate_as(
    function: &str,
    (name, token, resource_path): (fmi3String, fmi3String, fmi3String),
    logging_on: bool,
    (env, log): (fmi3InstanceEnvironment, fmi3LogMessageCallback),
    check: impl FnOnce(&'static ModelMeta) -> Result<(), String>,
    make: impl FnOnce(&'static ModelMeta, Logger, &StartValues, &str) -> Option<Box<dyn Component>>,
) -> Option<Box<dyn Component>> {
    let logger = logger_for(name, env, log, logging_on);
    let fail = |msg: String| {
        logger.log(Category::Error, &format!("{function}: {msg}"));
        None
    };
    let (name, meta) = match model_of(name, token) {
        Ok(m) => m,
        Err(e) => return fail(e),
    };
    if let Err(e) = check(meta) {
        return fail(e);
    }
    match start_values_at(meta, resource_path, &logger) {
        Ok(start) => make(meta, logger, &start, name),
        Err(e) => fail(e),
    }
}

fn instantiate(a: &CoSimulationArgs) -> Option<Box<dyn Component>> {
    let f = "fmi3InstantiateCoSimulation";
    let check = |meta: &'static ModelMeta| {
        if a.event_mode_used && meta.clocks.is_empty() {
            return Err(format!(
                "eventModeUsed = true, but {} has no Event Mode (hasEventMode=\"false\"); instantiate with eventModeUsed = false",
                meta.model_identifier
            ));
        }
        if a.required_intermediate > 0 {
            if a.required_intermediate_ptr.is_null() {
                return Err(format!(
                    "requiredIntermediateVariables is NULL but nRequiredIntermediateVariables = {}",
                    a.required_intermediate
                ));
            }
            return Err(format!(
                "nRequiredIntermediateVariables = {}, but this FMU provides no intermediate update (providesIntermediateUpdate=\"false\"); expected 0",
                a.required_intermediate
            ));
        }
        Ok(())
    };
    let clocking = if a.event_mode_used { Clocking::EventMode } else { Clocking::Off };
    instantiate_as(
        f,
        (a.name, a.token, a.resource_path),
        a.logging_on,
        (a.env, a.log),
        check,
        |meta, logger, start, name| create_clocked(f, meta, logger, start, clocking, (name, a.env, a.log)),
    )
}

/// [`create`] of a Co-Simulation or Scheduled Execution instance that uses the model's
/// clocks as `clocking` says.
fn create_clocked(
    function: &str,
    meta: &'static ModelMeta,
    logger: Logger,
    start: &StartValues,
    clocking: Clocking,
    (name, env, log): (&str, fmi3InstanceEnvironment, fmi3LogMessageCallback),
) -> Option<Box<dyn Component>> {
    let mut c = create(function, meta, logger, start, false, (name, env, log))?;
    if let Err(e) = c.use_clocking(clocking) {
        c.logger().log(Category::Error, &format!("{function}: {e}"));
        return None;
    }
    if clocking != Clocking::Off {
        let how = match clocking {
            Clocking::Scheduled => "Scheduled Execution",
            _ => "Co-Simulation with Event Mode",
        };
        c.logger().log(Category::Events, &format!("{how}: the clocks are activated by the importer"));
    }
    Some(c)
}

#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    instanceName: fmi3String,
    instantiationToken: fmi3String,
    resourcePath: fmi3String,
    _visible: fmi3Boolean,
    loggingOn: fmi3Boolean,
    eventModeUsed: fmi3Boolean,
    _earlyReturnAllowed: fmi3Boolean,
    requiredIntermediateVariables: *const fmi3ValueReference,
    nRequiredIntermediateVariables: usize,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: fmi3LogMessageCallback,
    _intermediateUpdate: fmi3IntermediateUpdateCallback,
) -> fmi3Instance {
    let args = CoSimulationArgs {
        name: instanceName,
        token: instantiationToken,
        resource_path: resourcePath,
        logging_on: loggingOn != FMI3_FALSE,
        event_mode_used: eventModeUsed != FMI3_FALSE,
        required_intermediate: nRequiredIntermediateVariables,
        required_intermediate_ptr: requiredIntermediateVariables,
        env: instanceEnvironment,
        log: logMessage,
    };
    match catch_unwind(AssertUnwindSafe(|| instantiate(&args))) {
        Ok(Some(component)) => register(component),
        Ok(None) => ptr::null_mut(),
        Err(p) => {
            log_instantiation_panic(
                "fmi3InstantiateCoSimulation",
                &*p,
                instanceName,
                instanceEnvironment,
                logMessage,
            );
            ptr::null_mut()
        }
    }
}

/// Logs a panic caught in an instantiation function (none is expected) through the host's
/// callback, itself guarded, so that the host learns why it got NULL.
pub(super) fn log_instantiation_panic(
    function: &str,
    p: &(dyn std::any::Any + Send),
    name: fmi3String,
    env: fmi3InstanceEnvironment,
    log: fmi3LogMessageCallback,
) {
    let text =
        format!("{function}: internal error ({}); please report it", super::super::fmi2::api::panic_text(p));
    let _ = catch_unwind(AssertUnwindSafe(|| logger_for(name, env, log, true).log(Category::Error, &text)));
}

fn instantiate_scheduled(
    name: fmi3String,
    token: fmi3String,
    resource_path: fmi3String,
    logging_on: bool,
    env: fmi3InstanceEnvironment,
    log: fmi3LogMessageCallback,
) -> Option<Box<dyn Component>> {
    let f = "fmi3InstantiateScheduledExecution";
    let check = |meta: &'static ModelMeta| {
        if !meta.clocks.is_empty() {
            return Ok(());
        }
        let with: Vec<&str> =
            ModelMeta::all().iter().filter(|m| !m.clocks.is_empty()).map(|m| m.model_identifier).collect();
        Err(format!(
            "{} has no clocks, so it provides no ScheduledExecution interface (no <ScheduledExecution> element in its modelDescription.xml); use fmi3InstantiateCoSimulation (Scheduled Execution: {})",
            meta.model_identifier,
            with.join(", ")
        ))
    };
    instantiate_as(
        f,
        (name, token, resource_path),
        logging_on,
        (env, log),
        check,
        |meta, logger, start, name| {
            create_clocked(f, meta, logger, start, Clocking::Scheduled, (name, env, log))
        },
    )
}

/// Scheduled Execution (FMI 3.0, chapter 5) for the models with clocks. The constant
/// input clocks never call `clockUpdate`, and the partitions take no lock, so
/// `lockPreemption` and `unlockPreemption` are not called either.
#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
    instanceName: fmi3String,
    instantiationToken: fmi3String,
    resourcePath: fmi3String,
    _visible: fmi3Boolean,
    loggingOn: fmi3Boolean,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: fmi3LogMessageCallback,
    _clockUpdate: fmi3ClockUpdateCallback,
    _lockPreemption: fmi3PreemptionCallback,
    _unlockPreemption: fmi3PreemptionCallback,
) -> fmi3Instance {
    let r = catch_unwind(AssertUnwindSafe(|| {
        instantiate_scheduled(
            instanceName,
            instantiationToken,
            resourcePath,
            loggingOn != FMI3_FALSE,
            instanceEnvironment,
            logMessage,
        )
    }));
    match r {
        Ok(Some(component)) => register(component),
        Ok(None) => ptr::null_mut(),
        Err(p) => {
            log_instantiation_panic(
                "fmi3InstantiateScheduledExecution",
                &*p,
                instanceName,
                instanceEnvironment,
                logMessage,
            );
            ptr::null_mut()
        }
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3FreeInstance(c: fmi3Instance) {
    // SAFETY: `unregister` touches only registered handles.
    unsafe { unregister(c) }
}

// ---------------------------------------------------------------- life cycle

#[no_mangle]
pub extern "C" fn fmi3EnterInitializationMode(
    c: fmi3Instance,
    toleranceDefined: fmi3Boolean,
    tolerance: fmi3Float64,
    startTime: fmi3Float64,
    stopTimeDefined: fmi3Boolean,
    stopTime: fmi3Float64,
) -> fmi3Status {
    call(c, "fmi3EnterInitializationMode", mask::ENTER_INIT, |i| {
        i.setup_experiment(
            (toleranceDefined != FMI3_FALSE).then_some(tolerance),
            startTime,
            (stopTimeDefined != FMI3_FALSE).then_some(stopTime),
        )?;
        i.enter_initialization_mode()
    })
}

#[no_mangle]
pub extern "C" fn fmi3ExitInitializationMode(c: fmi3Instance) -> fmi3Status {
    call(c, "fmi3ExitInitializationMode", mask::EXIT_INIT, |i| i.exit_initialization_mode())
}

#[no_mangle]
pub extern "C" fn fmi3Terminate(c: fmi3Instance) -> fmi3Status {
    call(c, "fmi3Terminate", mask::TERMINATE, |i| i.terminate())
}

#[no_mangle]
pub extern "C" fn fmi3Reset(c: fmi3Instance) -> fmi3Status {
    call(c, "fmi3Reset", mask::RESET, |i| i.reset())
}

// ---------------------------------------------------------------- values

macro_rules! getter {
    ($name:ident, $t:ty, $method:ident) => {
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            c: fmi3Instance,
            valueReferences: *const fmi3ValueReference,
            nValueReferences: usize,
            values: *mut $t,
            nValues: usize,
        ) -> fmi3Status {
            call(c, stringify!($name), mask::GET3, |i| {
                let f = stringify!($name);
                // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
                let vr = unsafe { slice(valueReferences, nValueReferences, f, "valueReferences[]")? };
                // SAFETY: the FMI standard makes the caller pass a writable array of at least this length, not aliased by the other arguments; NULL is refused by `slice_mut`.
                let out = unsafe { slice_mut(values, nValues, f, "values[]")? };
                check_counts(f, nValueReferences, nValues)?;
                i.$method(f, vr, out)
            })
        }
    };
}

macro_rules! setter {
    ($name:ident, $t:ty, $method:ident, $mask:expr) => {
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            c: fmi3Instance,
            valueReferences: *const fmi3ValueReference,
            nValueReferences: usize,
            values: *const $t,
            nValues: usize,
        ) -> fmi3Status {
            call(c, stringify!($name), $mask, |i| {
                let f = stringify!($name);
                // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
                let vr = unsafe { slice(valueReferences, nValueReferences, f, "valueReferences[]")? };
                // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
                let v = unsafe { slice(values, nValues, f, "values[]")? };
                check_counts(f, nValueReferences, nValues)?;
                i.$method(f, vr, v)
            })
        }
    };
}

getter!(fmi3GetFloat64, fmi3Float64, get_float64);
getter!(fmi3GetInt32, fmi3Int32, get_int32);
getter!(fmi3GetInt64, fmi3Int64, get_int64);
getter!(fmi3GetBoolean, fmi3Boolean, get_boolean3);
setter!(fmi3SetFloat64, fmi3Float64, set_float64, mask::SET_REAL);
setter!(fmi3SetInt32, fmi3Int32, set_int32, mask::SET_OTHER);
setter!(fmi3SetInt64, fmi3Int64, set_int64, mask::SET_OTHER);
setter!(fmi3SetBoolean, fmi3Boolean, set_boolean3, mask::SET_OTHER);

/// Accessors of a type none of the models has: the arguments are checked, and any value
/// reference is refused with what it names.
macro_rules! absent_getter {
    ($name:ident, $t:ty, $type_name:literal) => {
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            c: fmi3Instance,
            valueReferences: *const fmi3ValueReference,
            nValueReferences: usize,
            values: *mut $t,
            nValues: usize,
        ) -> fmi3Status {
            call(c, stringify!($name), mask::GET3, |i| {
                let f = stringify!($name);
                // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
                let vr = unsafe { slice(valueReferences, nValueReferences, f, "valueReferences[]")? };
                // SAFETY: the FMI standard makes the caller pass a writable array of at least this length, not aliased by the other arguments; NULL is refused by `slice_mut`.
                unsafe { slice_mut(values, nValues, f, "values[]")? };
                check_counts(f, nValueReferences, nValues)?;
                i.check_fmi3_refs(f, $type_name, vr)
            })
        }
    };
}

macro_rules! absent_setter {
    ($name:ident, $t:ty, $type_name:literal) => {
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            c: fmi3Instance,
            valueReferences: *const fmi3ValueReference,
            nValueReferences: usize,
            values: *const $t,
            nValues: usize,
        ) -> fmi3Status {
            call(c, stringify!($name), mask::SET_OTHER, |i| {
                let f = stringify!($name);
                // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
                let vr = unsafe { slice(valueReferences, nValueReferences, f, "valueReferences[]")? };
                // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
                unsafe { slice(values, nValues, f, "values[]")? };
                check_counts(f, nValueReferences, nValues)?;
                i.check_fmi3_refs(f, $type_name, vr)
            })
        }
    };
}

absent_getter!(fmi3GetFloat32, fmi3Float32, "Float32");
absent_getter!(fmi3GetInt8, fmi3Int8, "Int8");
absent_getter!(fmi3GetUInt8, fmi3UInt8, "UInt8");
absent_getter!(fmi3GetInt16, fmi3Int16, "Int16");
absent_getter!(fmi3GetUInt16, fmi3UInt16, "UInt16");
absent_getter!(fmi3GetUInt32, fmi3UInt32, "UInt32");
absent_getter!(fmi3GetUInt64, fmi3UInt64, "UInt64");
absent_getter!(fmi3GetString, fmi3String, "String");
absent_setter!(fmi3SetFloat32, fmi3Float32, "Float32");
absent_setter!(fmi3SetInt8, fmi3Int8, "Int8");
absent_setter!(fmi3SetUInt8, fmi3UInt8, "UInt8");
absent_setter!(fmi3SetInt16, fmi3Int16, "Int16");
absent_setter!(fmi3SetUInt16, fmi3UInt16, "UInt16");
absent_setter!(fmi3SetUInt32, fmi3UInt32, "UInt32");
absent_setter!(fmi3SetUInt64, fmi3UInt64, "UInt64");
absent_setter!(fmi3SetString, fmi3String, "String");

#[no_mangle]
pub unsafe extern "C" fn fmi3GetBinary(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    valueSizes: *mut usize,
    values: *mut fmi3Binary,
    nValues: usize,
) -> fmi3Status {
    call(c, "fmi3GetBinary", mask::GET3, |i| {
        let f = "fmi3GetBinary";
        // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
        let vr = unsafe { slice(valueReferences, nValueReferences, f, "valueReferences[]")? };
        // SAFETY: the FMI standard makes the caller pass a writable array of at least this length, not aliased by the other arguments; NULL is refused by `slice_mut`.
        unsafe { slice_mut(valueSizes, nValues, f, "valueSizes[]")? };
        // SAFETY: the FMI standard makes the caller pass a writable array of at least this length, not aliased by the other arguments; NULL is refused by `slice_mut`.
        unsafe { slice_mut(values, nValues, f, "values[]")? };
        check_counts(f, nValueReferences, nValues)?;
        i.check_fmi3_refs(f, "Binary", vr)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetBinary(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    valueSizes: *const usize,
    values: *const fmi3Binary,
    nValues: usize,
) -> fmi3Status {
    call(c, "fmi3SetBinary", mask::SET_OTHER, |i| {
        let f = "fmi3SetBinary";
        // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
        let vr = unsafe { slice(valueReferences, nValueReferences, f, "valueReferences[]")? };
        // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
        unsafe { slice(valueSizes, nValues, f, "valueSizes[]")? };
        // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
        unsafe { slice(values, nValues, f, "values[]")? };
        check_counts(f, nValueReferences, nValues)?;
        i.check_fmi3_refs(f, "Binary", vr)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetClock(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Clock,
) -> fmi3Status {
    call(c, "fmi3GetClock", mask::ANY, |i| {
        let f = "fmi3GetClock";
        // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
        let vr = unsafe { slice(valueReferences, nValueReferences, f, "valueReferences[]")? };
        // SAFETY: as above.
        let out = unsafe { slice_mut(values, nValueReferences, f, "values[]")? };
        i.get_clocks(f, vr, out)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetClock(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3Clock,
) -> fmi3Status {
    call(c, "fmi3SetClock", mask::ANY, |i| {
        let f = "fmi3SetClock";
        // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
        let vr = unsafe { slice(valueReferences, nValueReferences, f, "valueReferences[]")? };
        // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
        let on = unsafe { slice(values, nValueReferences, f, "values[]")? };
        i.set_clocks(f, vr, on)
    })
}

// ---------------------------------------------------------------- dependencies

#[no_mangle]
pub unsafe extern "C" fn fmi3GetNumberOfVariableDependencies(
    c: fmi3Instance,
    valueReference: fmi3ValueReference,
    nDependencies: *mut usize,
) -> fmi3Status {
    call(c, "fmi3GetNumberOfVariableDependencies", mask::ANY, |i| {
        let f = "fmi3GetNumberOfVariableDependencies";
        if nDependencies.is_null() {
            return Err(null(f, "nDependencies"));
        }
        let n = i.dependencies(f, valueReference)?.len();
        // SAFETY: `nDependencies` was checked non-NULL above; the standard makes it point to writable storage of its type.
        unsafe { *nDependencies = n };
        Ok(false)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetVariableDependencies(
    c: fmi3Instance,
    dependent: fmi3ValueReference,
    elementIndicesOfDependent: *mut usize,
    independents: *mut fmi3ValueReference,
    elementIndicesOfIndependents: *mut usize,
    dependencyKinds: *mut fmi3DependencyKind,
    nDependencies: usize,
) -> fmi3Status {
    call(c, "fmi3GetVariableDependencies", mask::ANY, |i| {
        let f = "fmi3GetVariableDependencies";
        // SAFETY: `slice_mut` only checks and borrows the caller's arrays of the stated length (the standard's contract); NULL with a non-zero length is refused.
        let (element, independent, element_of_independent, kinds) = unsafe {
            (
                slice_mut(elementIndicesOfDependent, nDependencies, f, "elementIndicesOfDependent[]")?,
                slice_mut(independents, nDependencies, f, "independents[]")?,
                slice_mut(elementIndicesOfIndependents, nDependencies, f, "elementIndicesOfIndependents[]")?,
                slice_mut(dependencyKinds, nDependencies, f, "dependencyKinds[]")?,
            )
        };
        let deps = i.dependencies(f, dependent)?;
        if deps.len() != nDependencies {
            return Err(Refusal::error(format!(
                "{f}: nDependencies = {nDependencies}, but value reference {dependent} has {} dependencies (ask fmi3GetNumberOfVariableDependencies)",
                deps.len()
            )));
        }
        // Scalars only: element index 0 for the dependent and every independent.
        for (k, &(r, kind)) in deps.iter().enumerate() {
            element[k] = 0;
            independent[k] = r;
            element_of_independent[k] = 0;
            kinds[k] = kind.fmi3();
        }
        Ok(false)
    })
}

// ---------------------------------------------------------------- FMU state

#[no_mangle]
pub unsafe extern "C" fn fmi3GetFMUState(c: fmi3Instance, FMUState: *mut fmi3FMUState) -> fmi3Status {
    // SAFETY: the FMU-state functions check every pointer (NULL, and the handle against the registry of live states) before they read or write through it.
    call(c, "fmi3GetFMUState", mask::FMU_STATE, |i| unsafe { fmu_state::get(i, V3, FMUState) })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetFMUState(c: fmi3Instance, FMUState: fmi3FMUState) -> fmi3Status {
    // SAFETY: the FMU-state functions check every pointer (NULL, and the handle against the registry of live states) before they read or write through it.
    call(c, "fmi3SetFMUState", mask::FMU_STATE, |i| unsafe { fmu_state::set(i, V3, FMUState) })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3FreeFMUState(c: fmi3Instance, FMUState: *mut fmi3FMUState) -> fmi3Status {
    // SAFETY: the FMU-state functions check every pointer (NULL, and the handle against the registry of live states) before they read or write through it.
    call(c, "fmi3FreeFMUState", mask::FMU_STATE, |i| unsafe {
        fmu_state::free(i, V3, "fmi3FreeFMUState", FMUState)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SerializedFMUStateSize(
    c: fmi3Instance,
    FMUState: fmi3FMUState,
    size: *mut usize,
) -> fmi3Status {
    // SAFETY: the FMU-state functions check every pointer (NULL, and the handle against the registry of live states) before they read or write through it.
    call(c, "fmi3SerializedFMUStateSize", mask::FMU_STATE, |i| unsafe {
        fmu_state::size(i, V3, "fmi3SerializedFMUStateSize", FMUState, size)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SerializeFMUState(
    c: fmi3Instance,
    FMUState: fmi3FMUState,
    serializedState: *mut fmi3Byte,
    size: usize,
) -> fmi3Status {
    // SAFETY: the FMU-state functions check every pointer (NULL, and the handle against the registry of live states) before they read or write through it.
    call(c, "fmi3SerializeFMUState", mask::FMU_STATE, |i| unsafe {
        fmu_state::serialize(
            i,
            V3,
            "fmi3SerializeFMUState",
            "fmi3SerializedFMUStateSize",
            FMUState,
            serializedState,
            size,
        )
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3DeserializeFMUState(
    c: fmi3Instance,
    serializedState: *const fmi3Byte,
    size: usize,
    FMUState: *mut fmi3FMUState,
) -> fmi3Status {
    // SAFETY: the FMU-state functions check every pointer (NULL, and the handle against the registry of live states) before they read or write through it.
    call(c, "fmi3DeserializeFMUState", mask::FMU_STATE, |i| unsafe {
        fmu_state::deserialize(i, V3, serializedState, size, FMUState)
    })
}

// ---------------------------------------------------------------- derivatives

/// fmi3GetDirectionalDerivative (`adjoint` false: a seed per known, a sensitivity per
/// unknown) and fmi3GetAdjointDerivative (a seed per unknown, a sensitivity per known);
/// every variable is a scalar, so each array has one element per value reference.
fn derivative(
    c: fmi3Instance,
    f: &'static str,
    adjoint: bool,
    unknowns: *const fmi3ValueReference,
    nUnknowns: usize,
    knowns: *const fmi3ValueReference,
    nKnowns: usize,
    seed: *const fmi3Float64,
    nSeed: usize,
    sensitivity: *mut fmi3Float64,
    nSensitivity: usize,
) -> fmi3Status {
    call(c, f, mask::DIRECTIONAL_DERIVATIVE, |i| {
        let (n_seed, n_sensitivity, per_seed, per_sensitivity) = if adjoint {
            (nUnknowns, nKnowns, "nUnknowns", "nKnowns")
        } else {
            (nKnowns, nUnknowns, "nKnowns", "nUnknowns")
        };
        if nSeed != n_seed || nSensitivity != n_sensitivity {
            return Err(Refusal::error(format!(
                "{f}: nSeed = {nSeed} and nSensitivity = {nSensitivity}; expected nSeed = {per_seed} = {n_seed} and nSensitivity = {per_sensitivity} = {n_sensitivity} (every variable is a scalar)"
            )));
        }
        // SAFETY: `slice` and `slice_mut` only check and borrow the caller's arrays of the stated lengths (the standard's contract); NULL with a non-zero length is refused.
        let (unknowns, knowns, seed, out) = unsafe {
            (
                slice(unknowns, nUnknowns, f, "unknowns[]")?,
                slice(knowns, nKnowns, f, "knowns[]")?,
                slice(seed, nSeed, f, "seed[]")?,
                slice_mut(sensitivity, nSensitivity, f, "sensitivity[]")?,
            )
        };
        if adjoint {
            i.adjoint_derivative(f, unknowns, knowns, seed, out)
        } else {
            i.directional_derivative(f, unknowns, knowns, seed, out)
        }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetDirectionalDerivative(
    c: fmi3Instance,
    unknowns: *const fmi3ValueReference,
    nUnknowns: usize,
    knowns: *const fmi3ValueReference,
    nKnowns: usize,
    seed: *const fmi3Float64,
    nSeed: usize,
    sensitivity: *mut fmi3Float64,
    nSensitivity: usize,
) -> fmi3Status {
    derivative(
        c,
        "fmi3GetDirectionalDerivative",
        false,
        unknowns,
        nUnknowns,
        knowns,
        nKnowns,
        seed,
        nSeed,
        sensitivity,
        nSensitivity,
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetAdjointDerivative(
    c: fmi3Instance,
    unknowns: *const fmi3ValueReference,
    nUnknowns: usize,
    knowns: *const fmi3ValueReference,
    nKnowns: usize,
    seed: *const fmi3Float64,
    nSeed: usize,
    sensitivity: *mut fmi3Float64,
    nSensitivity: usize,
) -> fmi3Status {
    derivative(
        c,
        "fmi3GetAdjointDerivative",
        true,
        unknowns,
        nUnknowns,
        knowns,
        nKnowns,
        seed,
        nSeed,
        sensitivity,
        nSensitivity,
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetOutputDerivatives(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    orders: *const fmi3Int32,
    values: *mut fmi3Float64,
    nValues: usize,
) -> fmi3Status {
    call(c, "fmi3GetOutputDerivatives", mask::OUTPUT_DERIVATIVES, |_| {
        let f = "fmi3GetOutputDerivatives";
        // SAFETY: `slice` and `slice_mut` only check and borrow the caller's arrays of the stated lengths (the standard's contract); NULL with a non-zero length is refused.
        unsafe {
            slice(valueReferences, nValueReferences, f, "valueReferences[]")?;
            slice(orders, nValueReferences, f, "orders[]")?;
            slice_mut(values, nValues, f, "values[]")?;
        }
        Err(Refusal::error(format!(
            "{f}: this FMU provides no output derivatives (maxOutputDerivativeOrder=\"0\")"
        )))
    })
}

// ---------------------------------------------------------------- configuration mode

#[no_mangle]
pub extern "C" fn fmi3EnterConfigurationMode(c: fmi3Instance) -> fmi3Status {
    refuse(
        c,
        "fmi3EnterConfigurationMode",
        "this FMU has no structural parameters, so it has no Configuration Mode",
    )
}

#[no_mangle]
pub extern "C" fn fmi3ExitConfigurationMode(c: fmi3Instance) -> fmi3Status {
    refuse(
        c,
        "fmi3ExitConfigurationMode",
        "this FMU has no structural parameters and is never in Configuration Mode",
    )
}

// ---------------------------------------------------------------- clocks

/// A clock-timing getter: the value references are checked and each clock's timing is
/// written by `write(index, timing)`, only once every reference is a clock.
fn clock_timing_call(
    c: fmi3Instance,
    f: &'static str,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    mut write: impl FnMut(usize, ClockTiming) -> Result<(), Refusal>,
) -> fmi3Status {
    call(c, f, mask::CLOCK_TIMING, |i| {
        // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
        let vr = unsafe { slice(valueReferences, nValueReferences, f, "valueReferences[]")? };
        for &r in vr {
            i.clock_timing(f, r)?;
        }
        for (n, &r) in vr.iter().enumerate() {
            write(n, i.clock_timing(f, r)?)?;
        }
        Ok(false)
    })
}

/// The refusal of a fraction for a clock whose interval is no exact decimal fraction.
fn no_fraction(f: &str, t: &ClockTiming) -> Refusal {
    Refusal::error(format!(
        "{f}: the interval {} s is no exact fraction counter / 10^n (supportsFraction=\"false\"); use fmi3GetIntervalDecimal",
        t.interval
    ))
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetIntervalDecimal(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    intervals: *mut fmi3Float64,
    qualifiers: *mut fmi3IntervalQualifier,
) -> fmi3Status {
    let f = "fmi3GetIntervalDecimal";
    // SAFETY: `slice_mut` only checks and borrows the caller's arrays of the stated length (the standard's contract); NULL with a non-zero length is refused.
    let out = unsafe {
        (
            slice_mut(intervals, nValueReferences, f, "intervals[]"),
            slice_mut(qualifiers, nValueReferences, f, "qualifiers[]"),
        )
    };
    let (intervals, qualifiers) = match out {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) | (_, Err(e)) => return call(c, f, mask::ANY, |_| Err(e)),
    };
    clock_timing_call(c, f, valueReferences, nValueReferences, |n, t| {
        intervals[n] = t.interval;
        qualifiers[n] = FMI3_INTERVAL_UNCHANGED;
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetIntervalFraction(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    counters: *mut fmi3UInt64,
    resolutions: *mut fmi3UInt64,
    qualifiers: *mut fmi3IntervalQualifier,
) -> fmi3Status {
    let f = "fmi3GetIntervalFraction";
    // SAFETY: `slice_mut` only checks and borrows the caller's arrays of the stated length (the standard's contract); NULL with a non-zero length is refused.
    let out = unsafe {
        (
            slice_mut(counters, nValueReferences, f, "counters[]"),
            slice_mut(resolutions, nValueReferences, f, "resolutions[]"),
            slice_mut(qualifiers, nValueReferences, f, "qualifiers[]"),
        )
    };
    let (counters, resolutions, qualifiers) = match out {
        (Ok(a), Ok(b), Ok(q)) => (a, b, q),
        (Err(e), _, _) | (_, Err(e), _) | (_, _, Err(e)) => return call(c, f, mask::ANY, |_| Err(e)),
    };
    clock_timing_call(c, f, valueReferences, nValueReferences, |n, t| {
        let (counter, resolution) = t.fraction.ok_or_else(|| no_fraction(f, &t))?;
        counters[n] = counter;
        resolutions[n] = resolution;
        qualifiers[n] = FMI3_INTERVAL_UNCHANGED;
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetShiftDecimal(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    shifts: *mut fmi3Float64,
) -> fmi3Status {
    let f = "fmi3GetShiftDecimal";
    // SAFETY: `slice_mut` only checks and borrows the caller's array of the stated length (the standard's contract); NULL with a non-zero length is refused.
    let shifts = match unsafe { slice_mut(shifts, nValueReferences, f, "shifts[]") } {
        Ok(s) => s,
        Err(e) => return call(c, f, mask::ANY, |_| Err(e)),
    };
    clock_timing_call(c, f, valueReferences, nValueReferences, |n, t| {
        shifts[n] = t.shift;
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetShiftFraction(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    counters: *mut fmi3UInt64,
    resolutions: *mut fmi3UInt64,
) -> fmi3Status {
    let f = "fmi3GetShiftFraction";
    // SAFETY: `slice_mut` only checks and borrows the caller's arrays of the stated length (the standard's contract); NULL with a non-zero length is refused.
    let out = unsafe {
        (
            slice_mut(counters, nValueReferences, f, "counters[]"),
            slice_mut(resolutions, nValueReferences, f, "resolutions[]"),
        )
    };
    let (counters, resolutions) = match out {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) | (_, Err(e)) => return call(c, f, mask::ANY, |_| Err(e)),
    };
    clock_timing_call(c, f, valueReferences, nValueReferences, |n, t| {
        let (_, resolution) = t.fraction.ok_or_else(|| no_fraction(f, &t))?;
        counters[n] = 0;
        resolutions[n] = resolution;
        Ok(())
    })
}

/// A clock-timing setter: the arrays are checked, then the constant clock refuses.
fn set_timing_call(
    c: fmi3Instance,
    f: &'static str,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    check: impl FnOnce() -> Result<(), Refusal>,
) -> fmi3Status {
    call(c, f, mask::ANY, |i| {
        // SAFETY: the FMI standard makes the caller pass an array of at least this length; a NULL array with a non-zero length is refused by `slice`.
        let vr = unsafe { slice(valueReferences, nValueReferences, f, "valueReferences[]")? };
        check()?;
        i.set_clock_timing(f, vr)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetIntervalDecimal(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    intervals: *const fmi3Float64,
) -> fmi3Status {
    let f = "fmi3SetIntervalDecimal";
    // SAFETY: `slice` only checks and borrows the caller's array of the stated length (the standard's contract); NULL with a non-zero length is refused.
    set_timing_call(c, f, valueReferences, nValueReferences, || unsafe {
        slice(intervals, nValueReferences, f, "intervals[]")?;
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetIntervalFraction(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    counters: *const fmi3UInt64,
    resolutions: *const fmi3UInt64,
) -> fmi3Status {
    let f = "fmi3SetIntervalFraction";
    // SAFETY: `slice` only checks and borrows the caller's arrays of the stated length (the standard's contract); NULL with a non-zero length is refused.
    set_timing_call(c, f, valueReferences, nValueReferences, || unsafe {
        slice(counters, nValueReferences, f, "counters[]")?;
        slice(resolutions, nValueReferences, f, "resolutions[]")?;
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetShiftDecimal(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    shifts: *const fmi3Float64,
) -> fmi3Status {
    let f = "fmi3SetShiftDecimal";
    // SAFETY: `slice` only checks and borrows the caller's array of the stated length (the standard's contract); NULL with a non-zero length is refused.
    set_timing_call(c, f, valueReferences, nValueReferences, || unsafe {
        slice(shifts, nValueReferences, f, "shifts[]")?;
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetShiftFraction(
    c: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    counters: *const fmi3UInt64,
    resolutions: *const fmi3UInt64,
) -> fmi3Status {
    let f = "fmi3SetShiftFraction";
    // SAFETY: `slice` only checks and borrows the caller's arrays of the stated length (the standard's contract); NULL with a non-zero length is refused.
    set_timing_call(c, f, valueReferences, nValueReferences, || unsafe {
        slice(counters, nValueReferences, f, "counters[]")?;
        slice(resolutions, nValueReferences, f, "resolutions[]")?;
        Ok(())
    })
}

#[no_mangle]
pub extern "C" fn fmi3EvaluateDiscreteStates(c: fmi3Instance) -> fmi3Status {
    refuse(c, "fmi3EvaluateDiscreteStates", "not provided (providesEvaluateDiscreteStates=\"false\")")
}

// ---------------------------------------------------------------- Co-Simulation

/// Refuses a Co-Simulation function on a Model Exchange instance.
fn co_simulation_only(i: &dyn Component, function: &str) -> Result<(), Refusal> {
    if i.is_model_exchange() {
        return Err(Refusal::error(format!(
            "{function}: a Co-Simulation function; this instance was instantiated for Model Exchange (fmi3InstantiateModelExchange)"
        )));
    }
    Ok(())
}

#[no_mangle]
pub extern "C" fn fmi3EnterStepMode(c: fmi3Instance) -> fmi3Status {
    call(c, "fmi3EnterStepMode", mask::ANY, |i| {
        let f = "fmi3EnterStepMode";
        co_simulation_only(i, f)?;
        // Refused, with the reason, without Event Mode (`Clocks`).
        i.enter_step_mode()
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3DoStep(
    c: fmi3Instance,
    currentCommunicationPoint: fmi3Float64,
    communicationStepSize: fmi3Float64,
    _noSetFMUStatePriorToCurrentPoint: fmi3Boolean,
    eventHandlingNeeded: *mut fmi3Boolean,
    terminateSimulation: *mut fmi3Boolean,
    earlyReturn: *mut fmi3Boolean,
    lastSuccessfulTime: *mut fmi3Float64,
) -> fmi3Status {
    call(c, "fmi3DoStep", mask::ANY, |i| {
        let f = "fmi3DoStep";
        // One test for the usual case; the checks that word a refusal, in their order, only
        // when it fails.
        if !i.can_step() {
            co_simulation_only(i, f)?;
            i.check_state(f, mask::DO_STEP)?;
        }
        if eventHandlingNeeded.is_null()
            | terminateSimulation.is_null()
            | earlyReturn.is_null()
            | lastSuccessfulTime.is_null()
        {
            check_step_outputs(eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime)?;
        }
        // The call is logged (category Calls) by `do_step`.
        let (warned, time) = i.do_step(currentCommunicationPoint, communicationStepSize)?;
        // SAFETY: checked non-NULL above; the host promises writable values.
        unsafe {
            *eventHandlingNeeded = FMI3_FALSE;
            *terminateSimulation = FMI3_FALSE;
            *earlyReturn = FMI3_FALSE;
            *lastSuccessfulTime = time;
        }
        Ok(warned)
    })
}

/// fmi3DoStep's output arguments, one by one: the refusal of the first that is NULL.
#[cold]
#[inline(never)]
fn check_step_outputs(
    event_handling_needed: *mut fmi3Boolean,
    terminate_simulation: *mut fmi3Boolean,
    early_return: *mut fmi3Boolean,
    last_successful_time: *mut fmi3Float64,
) -> Result<(), Refusal> {
    for (is_null, what) in [
        (event_handling_needed.is_null(), "eventHandlingNeeded"),
        (terminate_simulation.is_null(), "terminateSimulation"),
        (early_return.is_null(), "earlyReturn"),
        (last_successful_time.is_null(), "lastSuccessfulTime"),
    ] {
        if is_null {
            return Err(null("fmi3DoStep", what));
        }
    }
    Ok(())
}

// ---------------------------------------------------------------- Scheduled Execution

#[no_mangle]
pub extern "C" fn fmi3ActivateModelPartition(
    c: fmi3Instance,
    clockReference: fmi3ValueReference,
    activationTime: fmi3Float64,
) -> fmi3Status {
    call(c, "fmi3ActivateModelPartition", mask::ANY, |i| {
        i.activate_model_partition(clockReference, activationTime)
    })
}
