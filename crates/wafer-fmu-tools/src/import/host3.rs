//! The FMI 3.0 Co-Simulation host: loads an `.fmu` archive of FMI 3.0 (unzipped to a
//! temporary folder, `binaries/x86_64-linux/<modelIdentifier>.so`,
//! `binaries/aarch64-linux/<modelIdentifier>.so` on 64-bit ARM Linux, or
//! `binaries/x86_64-windows/<modelIdentifier>.dll` on Windows, opened with dlopen) and
//! drives it through the `fmi3*` functions the native master needs: instantiation for
//! Co-Simulation, initialization, Float64, Int32, Int64 (Enumeration) and Boolean values,
//! doStep, terminate, reset and free. The FMI 2.0 counterpart is [`super::host`]; both
//! report a failing call the same way ([`HostError`]: the model, the function, its status
//! and the messages the FMU logged).
//!
//! FMI 3.0's log callback has a fixed argument list (`instanceEnvironment, status,
//! category, message`), so unlike FMI 2.0's variadic logger it is declared exactly.
//!
//! Value references and types come from the archive's own `modelDescription.xml`
//! ([`Description`]): Float64 variables are [`Kind::Real`]; Int32, Int64 and Enumeration
//! variables are [`Kind::Integer`], set and read with fmi3SetInt32/fmi3GetInt32 (Int32) or
//! fmi3SetInt64/fmi3GetInt64 (Int64 and Enumeration, as FMI 3.0 prescribes for
//! enumerations).

#![allow(unsafe_code)] // loads and calls a foreign binary: every unsafe block states its SAFETY argument

use super::description::{Description, Interface};
use super::host::{library_extension, sym, unpack_and_load, HostError};
use super::Log;
use crate::description::{Kind, Start};
use std::borrow::Cow;
use std::cell::RefCell;
use std::collections::HashMap;
use std::ffi::{CStr, CString};
use std::os::raw::c_int;
use std::path::{Path, PathBuf};
use std::ptr;
use wafer_fmu::fmi3::types::*;

type Instantiate = unsafe extern "C" fn(
    fmi3String,
    fmi3String,
    fmi3String,
    fmi3Boolean,
    fmi3Boolean,
    fmi3Boolean,
    fmi3Boolean,
    *const fmi3ValueReference,
    usize,
    fmi3InstanceEnvironment,
    fmi3LogMessageCallback,
    fmi3IntermediateUpdateCallback,
) -> fmi3Instance;
// Statuses are taken as `c_int` and checked: a foreign binary may return any integer.
type NoArg = unsafe extern "C" fn(fmi3Instance) -> c_int;
type Free = unsafe extern "C" fn(fmi3Instance);
type SetDebugLogging = unsafe extern "C" fn(fmi3Instance, fmi3Boolean, usize, *const fmi3String) -> c_int;
type EnterInit = unsafe extern "C" fn(fmi3Instance, fmi3Boolean, f64, f64, fmi3Boolean, f64) -> c_int;
type Get<T> = unsafe extern "C" fn(fmi3Instance, *const fmi3ValueReference, usize, *mut T, usize) -> c_int;
type Set<T> = unsafe extern "C" fn(fmi3Instance, *const fmi3ValueReference, usize, *const T, usize) -> c_int;
type DoStep = unsafe extern "C" fn(
    fmi3Instance,
    f64,
    f64,
    fmi3Boolean,
    *mut fmi3Boolean,
    *mut fmi3Boolean,
    *mut fmi3Boolean,
    *mut f64,
) -> c_int;

type InstantiateMe = unsafe extern "C" fn(
    fmi3String,
    fmi3String,
    fmi3String,
    fmi3Boolean,
    fmi3Boolean,
    fmi3InstanceEnvironment,
    fmi3LogMessageCallback,
) -> fmi3Instance;
type UpdateDiscreteStates = unsafe extern "C" fn(
    fmi3Instance,
    *mut fmi3Boolean,
    *mut fmi3Boolean,
    *mut fmi3Boolean,
    *mut fmi3Boolean,
    *mut fmi3Boolean,
    *mut f64,
) -> c_int;
type CompletedStep =
    unsafe extern "C" fn(fmi3Instance, fmi3Boolean, *mut fmi3Boolean, *mut fmi3Boolean) -> c_int;
type SetTime = unsafe extern "C" fn(fmi3Instance, f64) -> c_int;
type GetVec = unsafe extern "C" fn(fmi3Instance, *mut f64, usize) -> c_int;
type SetVec = unsafe extern "C" fn(fmi3Instance, *const f64, usize) -> c_int;
type GetCount = unsafe extern "C" fn(fmi3Instance, *mut usize) -> c_int;
/// fmi3GetDirectionalDerivative and fmi3GetAdjointDerivative.
type Derivative = unsafe extern "C" fn(
    fmi3Instance,
    *const fmi3ValueReference,
    usize,
    *const fmi3ValueReference,
    usize,
    *const f64,
    usize,
    *mut f64,
    usize,
) -> c_int;

type InstantiateSe = unsafe extern "C" fn(
    fmi3String,
    fmi3String,
    fmi3String,
    fmi3Boolean,
    fmi3Boolean,
    fmi3InstanceEnvironment,
    fmi3LogMessageCallback,
    fmi3ClockUpdateCallback,
    fmi3PreemptionCallback,
    fmi3PreemptionCallback,
) -> fmi3Instance;
type SetClock =
    unsafe extern "C" fn(fmi3Instance, *const fmi3ValueReference, usize, *const fmi3Clock) -> c_int;
type GetIntervalDecimal = unsafe extern "C" fn(
    fmi3Instance,
    *const fmi3ValueReference,
    usize,
    *mut f64,
    *mut fmi3IntervalQualifier,
) -> c_int;
type GetShiftDecimal =
    unsafe extern "C" fn(fmi3Instance, *const fmi3ValueReference, usize, *mut f64) -> c_int;
type Activate = unsafe extern "C" fn(fmi3Instance, fmi3ValueReference, f64) -> c_int;

/// The functions of clocked Co-Simulation (Event Mode, FMI 3.0 section 4.2) and of
/// Scheduled Execution (section 5), looked up for an archive opened as Co-Simulation;
/// `None` where the binary does not export one.
struct ClockFunctions {
    instantiate_scheduled: Option<InstantiateSe>,
    enter_event_mode: Option<NoArg>,
    enter_step_mode: Option<NoArg>,
    set_clock: Option<SetClock>,
    update_discrete_states: Option<UpdateDiscreteStates>,
    get_interval_decimal: Option<GetIntervalDecimal>,
    get_shift_decimal: Option<GetShiftDecimal>,
    activate_model_partition: Option<Activate>,
}

/// How a Co-Simulation archive is instantiated (FMI 3.0): Co-Simulation without Event
/// Mode, with it (`eventModeUsed = true`, the importer activates the clocks in Event Mode),
/// or Scheduled Execution (the importer activates the model partitions).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clocked {
    Steps,
    EventMode,
    Scheduled,
}

/// The Model Exchange functions (FMI 3.0, section 3), looked up for an archive opened as
/// Model Exchange.
struct MeFunctions {
    instantiate: InstantiateMe,
    enter_event_mode: NoArg,
    update_discrete_states: UpdateDiscreteStates,
    enter_continuous_time_mode: NoArg,
    completed_integrator_step: CompletedStep,
    set_time: SetTime,
    set_continuous_states: SetVec,
    get_derivatives: GetVec,
    get_event_indicators: GetVec,
    get_continuous_states: GetVec,
    get_nominals: GetVec,
    number_of_continuous_states: GetCount,
    number_of_event_indicators: GetCount,
}

/// What fmi3UpdateDiscreteStates returned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscreteStates {
    pub discrete_states_need_update: bool,
    pub terminate_simulation: bool,
    pub nominals_changed: bool,
    pub values_changed: bool,
    /// nextEventTime when nextEventTimeDefined.
    pub next_event_time: Option<f64>,
}

struct Functions {
    /// Co-Simulation only.
    instantiate: Option<Instantiate>,
    me: Option<MeFunctions>,
    free: Free,
    enter_init: EnterInit,
    exit_init: NoArg,
    terminate: NoArg,
    reset: NoArg,
    get_float64: Get<f64>,
    set_float64: Set<f64>,
    get_float32: Get<f32>,
    set_float32: Set<f32>,
    get_int32: Get<i32>,
    set_int32: Set<i32>,
    get_int64: Get<i64>,
    set_int64: Set<i64>,
    get_boolean: Get<fmi3Boolean>,
    set_boolean: Set<fmi3Boolean>,
    /// Co-Simulation only.
    do_step: Option<DoStep>,
    clocks: ClockFunctions,
    /// `None` when the binary does not export them.
    directional_derivative: Option<Derivative>,
    adjoint_derivative: Option<Derivative>,
    set_debug_logging: Option<SetDebugLogging>,
}

/// How a variable is read and written.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Access {
    kind: Kind,
    vr: u32,
    /// Int64 or Enumeration: fmi3GetInt64/fmi3SetInt64 (else Int32 for [`Kind::Integer`]).
    wide: bool,
}

/// An unpacked FMI 3.0 Co-Simulation FMU with its binary loaded.
pub struct Fmu {
    interface: Interface,
    resources: CString,
    token: CString,
    model_identifier: String,
    variables: HashMap<String, Access>,
    description: Description,
    // Declared after everything that may hold its function pointers' results.
    functions: Functions,
    _library: libloading::Library,
    // Last: the folder is removed after the library is unloaded (Windows cannot delete a
    // loaded DLL).
    _dir: tempfile::TempDir,
}

/// The FMI 3.0 platform folder of this build (`binaries/<folder>/`: `x86_64-linux`,
/// `x86_64-windows` or `aarch64-linux`), from the exporter's platform table.
pub fn platform_folder() -> &'static str {
    crate::export::Platform::HOST.host_folder(crate::description::FmiVersion::V3)
}

impl Fmu {
    /// Checks that `archive` is an FMI 3.0 Co-Simulation FMU with a binary for this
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
                description.check_co_simulation3(&entries, platform_folder(), library_extension())
            }
            Interface::ModelExchange if !description.is_fmi3() => Err(format!(
                "{} is an FMI {} FMU; expected FMI 3.0 (fmiVersion=\"3.0\")",
                description.model_name, description.fmi_version
            )),
            Interface::ModelExchange => {
                description.check_model_exchange(&entries, platform_folder(), library_extension())
            }
        }
        .map_err(|e| format!("{}: {e}", archive.display()))?;
        let (dir, library) = unpack_and_load(archive, platform_folder(), &id)?;
        let variables = description
            .variables
            .iter()
            .filter_map(|v| {
                let wide = matches!(v.type_name.as_str(), "Int64" | "Enumeration");
                v.kind.map(|kind| (v.name.clone(), Access { kind, vr: v.value_reference, wide }))
            })
            .collect();
        let token = description.guid.clone();
        // SAFETY: each symbol is looked up with the signature of fmi3FunctionTypes.h.
        let functions = unsafe {
            Functions {
                instantiate: match interface {
                    Interface::CoSimulation => Some(sym(&library, "fmi3InstantiateCoSimulation")?),
                    Interface::ModelExchange => None,
                },
                me: match interface {
                    Interface::CoSimulation => None,
                    Interface::ModelExchange => Some(MeFunctions {
                        instantiate: sym(&library, "fmi3InstantiateModelExchange")?,
                        enter_event_mode: sym(&library, "fmi3EnterEventMode")?,
                        update_discrete_states: sym(&library, "fmi3UpdateDiscreteStates")?,
                        enter_continuous_time_mode: sym(&library, "fmi3EnterContinuousTimeMode")?,
                        completed_integrator_step: sym(&library, "fmi3CompletedIntegratorStep")?,
                        set_time: sym(&library, "fmi3SetTime")?,
                        set_continuous_states: sym(&library, "fmi3SetContinuousStates")?,
                        get_derivatives: sym(&library, "fmi3GetContinuousStateDerivatives")?,
                        get_event_indicators: sym(&library, "fmi3GetEventIndicators")?,
                        get_continuous_states: sym(&library, "fmi3GetContinuousStates")?,
                        get_nominals: sym(&library, "fmi3GetNominalsOfContinuousStates")?,
                        number_of_continuous_states: sym(&library, "fmi3GetNumberOfContinuousStates")?,
                        number_of_event_indicators: sym(&library, "fmi3GetNumberOfEventIndicators")?,
                    }),
                },
                free: sym(&library, "fmi3FreeInstance")?,
                enter_init: sym(&library, "fmi3EnterInitializationMode")?,
                exit_init: sym(&library, "fmi3ExitInitializationMode")?,
                terminate: sym(&library, "fmi3Terminate")?,
                reset: sym(&library, "fmi3Reset")?,
                get_float64: sym(&library, "fmi3GetFloat64")?,
                set_float64: sym(&library, "fmi3SetFloat64")?,
                get_float32: sym(&library, "fmi3GetFloat32")?,
                set_float32: sym(&library, "fmi3SetFloat32")?,
                get_int32: sym(&library, "fmi3GetInt32")?,
                set_int32: sym(&library, "fmi3SetInt32")?,
                get_int64: sym(&library, "fmi3GetInt64")?,
                set_int64: sym(&library, "fmi3SetInt64")?,
                get_boolean: sym(&library, "fmi3GetBoolean")?,
                set_boolean: sym(&library, "fmi3SetBoolean")?,
                do_step: match interface {
                    Interface::CoSimulation => Some(sym(&library, "fmi3DoStep")?),
                    Interface::ModelExchange => None,
                },
                clocks: ClockFunctions {
                    instantiate_scheduled: sym(&library, "fmi3InstantiateScheduledExecution").ok(),
                    enter_event_mode: sym(&library, "fmi3EnterEventMode").ok(),
                    enter_step_mode: sym(&library, "fmi3EnterStepMode").ok(),
                    set_clock: sym(&library, "fmi3SetClock").ok(),
                    update_discrete_states: sym(&library, "fmi3UpdateDiscreteStates").ok(),
                    get_interval_decimal: sym(&library, "fmi3GetIntervalDecimal").ok(),
                    get_shift_decimal: sym(&library, "fmi3GetShiftDecimal").ok(),
                    activate_model_partition: sym(&library, "fmi3ActivateModelPartition").ok(),
                },
                directional_derivative: sym(&library, "fmi3GetDirectionalDerivative").ok(),
                set_debug_logging: sym(&library, "fmi3SetDebugLogging").ok(),
                adjoint_derivative: sym(&library, "fmi3GetAdjointDerivative").ok(),
            }
        };
        // FMI 3.0 passes the absolute path of the resources folder, with a trailing
        // separator (not a URI).
        let mut resources = dir.path().join("resources").into_os_string().into_string().map_err(|p| {
            format!("the temporary folder {} is not a UTF-8 path", PathBuf::from(p).display())
        })?;
        resources.push(std::path::MAIN_SEPARATOR);
        Ok(Fmu {
            interface,
            resources: CString::new(resources).map_err(|e| e.to_string())?,
            token: CString::new(token).map_err(|e| e.to_string())?,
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

    fn access(&self, name: &str) -> Result<Access, HostError> {
        self.variables.get(name).copied().ok_or_else(|| {
            HostError(format!(
                "{} has no variable {name} of type Float64, Int32, Int64, Enumeration or Boolean",
                self.model_identifier
            ))
        })
    }

    /// The value reference and kind of variable `name`.
    pub fn variable(&self, name: &str) -> Result<(Kind, u32), HostError> {
        self.access(name).map(|a| (a.kind, a.vr))
    }

    /// The value reference of Float64 variable `name`.
    pub fn real(&self, name: &str) -> Result<u32, HostError> {
        match self.access(name)? {
            Access { kind: Kind::Real, vr, .. } => Ok(vr),
            _ => Err(HostError(format!("{}.{name} is not a Float64", self.model_identifier))),
        }
    }

    /// The interface the archive was opened for.
    pub fn interface(&self) -> Interface {
        self.interface
    }

    /// Instantiates the interface the archive was opened for: a co-simulation instance
    /// (fmi3InstantiateCoSimulation, without event mode, early return or intermediate
    /// variables), or a Model Exchange one (fmi3InstantiateModelExchange). With
    /// `logging_on`, an FMU that declares any of the standard's status categories
    /// ([`super::description::STATUS_LOG_CATEGORIES`]) is asked for those only (fmi3SetDebugLogging).
    pub fn instantiate(&self, instance_name: &str, logging_on: bool) -> Result<Slave<'_>, HostError> {
        self.instantiate_clocked(instance_name, logging_on, Clocked::Steps)
    }

    /// [`Fmu::instantiate`] of a Co-Simulation archive as `clocked` says: without Event Mode,
    /// with it (`eventModeUsed = true`), or for Scheduled Execution
    /// (fmi3InstantiateScheduledExecution; its callbacks are not given: the FMU's clocks
    /// are input clocks the importer activates).
    pub fn instantiate_clocked(
        &self,
        instance_name: &str,
        logging_on: bool,
        clocked: Clocked,
    ) -> Result<Slave<'_>, HostError> {
        let messages = Box::new(RefCell::new(Log::default()));
        let name = CString::new(instance_name).map_err(|e| HostError(e.to_string()))?;
        let env = &*messages as *const RefCell<Log> as *mut _;
        if let Some(me) = &self.functions.me {
            // SAFETY: every pointer is valid for the call; `messages`, the instance
            // environment, outlives the instance (it is freed after fmi3FreeInstance).
            let c = unsafe {
                (me.instantiate)(
                    name.as_ptr(),
                    self.token.as_ptr(),
                    self.resources.as_ptr(),
                    FMI3_FALSE,
                    fmi3Boolean::from(logging_on),
                    env,
                    Some(collect_log),
                )
            };
            return self.slave_of(c, messages, "fmi3InstantiateModelExchange", logging_on);
        }
        if clocked == Clocked::Scheduled {
            let f = self.functions.clocks.instantiate_scheduled.filter(|_| self.description.scheduled_execution).ok_or_else(|| {
                HostError(format!(
                    "{}: no Scheduled Execution interface (no <ScheduledExecution> element in its modelDescription.xml)",
                    self.model_identifier
                ))
            })?;
            // SAFETY: every pointer is valid for the call; `messages`, the instance
            // environment, outlives the instance (it is freed after fmi3FreeInstance).
            let c = unsafe {
                f(
                    name.as_ptr(),
                    self.token.as_ptr(),
                    self.resources.as_ptr(),
                    FMI3_FALSE,
                    fmi3Boolean::from(logging_on),
                    env,
                    Some(collect_log),
                    None,
                    None,
                    None,
                )
            };
            return self.slave_of(c, messages, "fmi3InstantiateScheduledExecution", logging_on);
        }
        let instantiate = self.functions.instantiate.ok_or_else(|| {
            HostError(format!("{}: fmi3InstantiateCoSimulation is not available", self.model_identifier))
        })?;
        // SAFETY: every pointer is valid for the call; `messages`, the instance
        // environment, outlives the instance (it is freed after fmi3FreeInstance).
        let c = unsafe {
            instantiate(
                name.as_ptr(),
                self.token.as_ptr(),
                self.resources.as_ptr(),
                FMI3_FALSE,
                fmi3Boolean::from(logging_on),
                fmi3Boolean::from(clocked == Clocked::EventMode),
                FMI3_FALSE,
                ptr::null(),
                0,
                env,
                Some(collect_log),
                None,
            )
        };
        self.slave_of(c, messages, "fmi3InstantiateCoSimulation", logging_on)
    }

    /// The instance `c` that the instantiation `function` returned, with its log
    /// (`messages`, its instance environment), asked for the status categories only with
    /// `logging_on`; NULL is the refusal with what the FMU logged.
    fn slave_of(
        &self,
        c: fmi3Instance,
        messages: Box<RefCell<Log>>,
        function: &str,
        logging_on: bool,
    ) -> Result<Slave<'_>, HostError> {
        if c.is_null() {
            return Err(HostError(format!(
                "{function} of {} returned NULL: {}",
                self.model_identifier,
                messages.borrow().joined()
            )));
        }
        let slave = Slave { fmu: self, c, messages };
        if logging_on {
            slave.log_status_only();
        }
        Ok(slave)
    }
}

unsafe extern "C" fn collect_log(
    env: fmi3InstanceEnvironment,
    status: c_int,
    category: fmi3String,
    message: fmi3String,
) {
    let read = |p: fmi3String| {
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
    // SAFETY: env is the RefCell we passed as instanceEnvironment.
    let sink = unsafe { &*(env as *const RefCell<Log>) };
    if let Ok(mut log) = sink.try_borrow_mut() {
        log.push(status, &read(category), &read(message));
    }
}

/// One instance of an FMI 3.0 [`Fmu`].
pub struct Slave<'a> {
    fmu: &'a Fmu,
    c: fmi3Instance,
    messages: Box<RefCell<Log>>,
}

impl Slave<'_> {
    /// Ok for fmi3OK and fmi3Warning; otherwise the model, the call, its status and what
    /// the FMU logged ([`super::check_status`]).
    #[inline]
    fn check(&self, call: &str, status: c_int) -> Result<(), HostError> {
        if status == 0 || status == 1 {
            return Ok(());
        }
        self.failed(call, status)
    }

    #[cold]
    #[inline(never)]
    fn failed(&self, call: &str, status: c_int) -> Result<(), HostError> {
        const NAMES: [&str; 5] = ["fmi3OK", "fmi3Warning", "fmi3Discard", "fmi3Error", "fmi3Fatal"];
        super::check_status(&self.fmu.model_identifier, call, status, &NAMES, &self.messages.borrow())
            .map(|_| ())
    }

    /// Asks the FMU for the log categories of its statuses only, where its description
    /// declares any ([`super::description::STATUS_LOG_CATEGORIES`]). A refusal leaves logging as instantiated
    /// (every category) and its message in the log.
    fn log_status_only(&self) {
        let Some(set) = self.fmu.functions.set_debug_logging else { return };
        let names = super::StatusCategories::of(&self.fmu.description);
        if let Some((n, pointers)) = names.pointers() {
            // SAFETY: `pointers` holds `n` NUL-terminated strings that outlive the call.
            let _ = unsafe { set(self.c, FMI3_TRUE, n, pointers) };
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

    /// The FMU this instance belongs to.
    pub fn fmu(&self) -> &Fmu {
        self.fmu
    }

    /// fmi3EnterInitializationMode with no tolerance, the start time and the stop time if
    /// given.
    pub fn enter_initialization_mode(&mut self, start: f64, stop: Option<f64>) -> Result<(), HostError> {
        // SAFETY: a live instance of this FMU.
        let s = unsafe {
            (self.fmu.functions.enter_init)(
                self.c,
                FMI3_FALSE,
                0.0,
                start,
                fmi3Boolean::from(stop.is_some()),
                stop.unwrap_or(0.0),
            )
        };
        self.check("fmi3EnterInitializationMode", s)
    }

    pub fn exit_initialization_mode(&mut self) -> Result<(), HostError> {
        // SAFETY: a live instance.
        let s = unsafe { (self.fmu.functions.exit_init)(self.c) };
        self.check("fmi3ExitInitializationMode", s)
    }

    pub fn terminate(&mut self) -> Result<(), HostError> {
        // SAFETY: a live instance.
        let s = unsafe { (self.fmu.functions.terminate)(self.c) };
        self.check("fmi3Terminate", s)
    }

    pub fn reset(&mut self) -> Result<(), HostError> {
        // SAFETY: a live instance.
        let s = unsafe { (self.fmu.functions.reset)(self.c) };
        self.check("fmi3Reset", s)
    }

    pub fn set_float64(&mut self, vr: &[u32], values: &[f64]) -> Result<(), HostError> {
        assert_eq!(vr.len(), values.len());
        // SAFETY: both slices hold vr.len() elements.
        let s = unsafe {
            (self.fmu.functions.set_float64)(self.c, vr.as_ptr(), vr.len(), values.as_ptr(), values.len())
        };
        self.check("fmi3SetFloat64", s)
    }

    pub fn get_float64(&mut self, vr: &[u32], out: &mut [f64]) -> Result<(), HostError> {
        assert_eq!(vr.len(), out.len());
        // SAFETY: both slices hold vr.len() elements.
        let s = unsafe {
            (self.fmu.functions.get_float64)(self.c, vr.as_ptr(), vr.len(), out.as_mut_ptr(), out.len())
        };
        self.check("fmi3GetFloat64", s)
    }

    pub fn set_float32(&mut self, vr: &[u32], values: &[f32]) -> Result<(), HostError> {
        assert_eq!(vr.len(), values.len());
        // SAFETY: both slices hold vr.len() elements.
        let s = unsafe {
            (self.fmu.functions.set_float32)(self.c, vr.as_ptr(), vr.len(), values.as_ptr(), values.len())
        };
        self.check("fmi3SetFloat32", s)
    }

    pub fn get_float32(&mut self, vr: &[u32], out: &mut [f32]) -> Result<(), HostError> {
        assert_eq!(vr.len(), out.len());
        // SAFETY: both slices hold vr.len() elements.
        let s = unsafe {
            (self.fmu.functions.get_float32)(self.c, vr.as_ptr(), vr.len(), out.as_mut_ptr(), out.len())
        };
        self.check("fmi3GetFloat32", s)
    }

    pub fn set_int32(&mut self, vr: &[u32], values: &[i32]) -> Result<(), HostError> {
        assert_eq!(vr.len(), values.len());
        // SAFETY: both slices hold vr.len() elements.
        let s = unsafe {
            (self.fmu.functions.set_int32)(self.c, vr.as_ptr(), vr.len(), values.as_ptr(), values.len())
        };
        self.check("fmi3SetInt32", s)
    }

    pub fn get_int32(&mut self, vr: &[u32], out: &mut [i32]) -> Result<(), HostError> {
        assert_eq!(vr.len(), out.len());
        // SAFETY: both slices hold vr.len() elements.
        let s = unsafe {
            (self.fmu.functions.get_int32)(self.c, vr.as_ptr(), vr.len(), out.as_mut_ptr(), out.len())
        };
        self.check("fmi3GetInt32", s)
    }

    /// fmi3SetInt64: Int64 and Enumeration variables.
    pub fn set_int64(&mut self, vr: &[u32], values: &[i64]) -> Result<(), HostError> {
        assert_eq!(vr.len(), values.len());
        // SAFETY: both slices hold vr.len() elements.
        let s = unsafe {
            (self.fmu.functions.set_int64)(self.c, vr.as_ptr(), vr.len(), values.as_ptr(), values.len())
        };
        self.check("fmi3SetInt64", s)
    }

    /// fmi3GetInt64: Int64 and Enumeration variables.
    pub fn get_int64(&mut self, vr: &[u32], out: &mut [i64]) -> Result<(), HostError> {
        assert_eq!(vr.len(), out.len());
        // SAFETY: both slices hold vr.len() elements.
        let s = unsafe {
            (self.fmu.functions.get_int64)(self.c, vr.as_ptr(), vr.len(), out.as_mut_ptr(), out.len())
        };
        self.check("fmi3GetInt64", s)
    }

    pub fn set_boolean(&mut self, vr: &[u32], values: &[bool]) -> Result<(), HostError> {
        assert_eq!(vr.len(), values.len());
        let bytes: Vec<fmi3Boolean> = values.iter().map(|&b| fmi3Boolean::from(b)).collect();
        // SAFETY: both buffers hold vr.len() elements.
        let s = unsafe {
            (self.fmu.functions.set_boolean)(self.c, vr.as_ptr(), vr.len(), bytes.as_ptr(), bytes.len())
        };
        self.check("fmi3SetBoolean", s)
    }

    pub fn get_boolean(&mut self, vr: &[u32], out: &mut [bool]) -> Result<(), HostError> {
        assert_eq!(vr.len(), out.len());
        let mut bytes = vec![FMI3_FALSE; vr.len()];
        // SAFETY: both buffers hold vr.len() elements.
        let s = unsafe {
            (self.fmu.functions.get_boolean)(self.c, vr.as_ptr(), vr.len(), bytes.as_mut_ptr(), bytes.len())
        };
        self.check("fmi3GetBoolean", s)?;
        for (o, b) in out.iter_mut().zip(bytes) {
            *o = b != FMI3_FALSE;
        }
        Ok(())
    }

    /// Sets a start value or input by name: Float64, Int32, Int64/Enumeration or Boolean.
    pub fn set_by_name(&mut self, name: &str, value: Start) -> Result<(), HostError> {
        let a = self.fmu.access(name)?;
        let type_name = match (a.kind, a.wide) {
            (Kind::Real, _) => "a Float64",
            (Kind::Integer, true) => "an Int64 or Enumeration",
            (Kind::Integer, false) => "an Int32",
            (Kind::Boolean, _) => "a Boolean",
        };
        match (a.kind, value) {
            (Kind::Real, Start::Real(x)) => self.set_float64(&[a.vr], &[x]),
            (Kind::Real, Start::Integer(i)) => self.set_float64(&[a.vr], &[f64::from(i)]),
            (Kind::Integer, Start::Integer(i)) if a.wide => self.set_int64(&[a.vr], &[i64::from(i)]),
            (Kind::Integer, Start::Integer(i)) => self.set_int32(&[a.vr], &[i]),
            (Kind::Boolean, Start::Boolean(b)) => self.set_boolean(&[a.vr], &[b]),
            (_, v) => Err(HostError(format!("{name} is {type_name} variable; {v:?} does not fit"))),
        }
    }

    /// fmi3DoStep from `t` over `h`. An FMU that asks to terminate, or returns early
    /// (which it may not, as this host does not allow it), is an error.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), HostError> {
        let (mut event, mut terminate, mut early, mut last) = (FMI3_FALSE, FMI3_FALSE, FMI3_FALSE, t);
        let do_step = self.fmu.functions.do_step.ok_or_else(|| {
            HostError(format!(
                "{}: opened as Model Exchange; fmi3DoStep is not available",
                self.fmu.model_identifier
            ))
        })?;
        // SAFETY: a live instance; the four out-pointers are valid for the call.
        let s =
            unsafe { do_step(self.c, t, h, FMI3_TRUE, &mut event, &mut terminate, &mut early, &mut last) };
        self.check("fmi3DoStep", s)?;
        if terminate != FMI3_FALSE {
            return Err(HostError(format!(
                "{}: fmi3DoStep(t = {t}, h = {h}) set terminateSimulation: {}",
                self.fmu.model_identifier,
                self.messages.borrow().joined()
            )));
        }
        if early != FMI3_FALSE {
            return Err(HostError(format!(
                "{}: fmi3DoStep(t = {t}, h = {h}) returned early at t = {last}; expected the full step (earlyReturnAllowed is false)",
                self.fmu.model_identifier
            )));
        }
        Ok(())
    }
}

impl Slave<'_> {
    fn me(&self) -> Result<&MeFunctions, HostError> {
        self.fmu.functions.me.as_ref().ok_or_else(|| {
            HostError(format!(
                "{}: opened as Co-Simulation; the Model Exchange functions are not available",
                self.fmu.model_identifier
            ))
        })
    }

    /// fmi3EnterEventMode.
    pub fn enter_event_mode(&mut self) -> Result<(), HostError> {
        let f = self.me()?.enter_event_mode;
        // SAFETY: a live Model Exchange instance.
        let s = unsafe { f(self.c) };
        self.check("fmi3EnterEventMode", s)
    }

    /// fmi3UpdateDiscreteStates: one step of the event iteration.
    pub fn update_discrete_states(&mut self) -> Result<DiscreteStates, HostError> {
        let f = self.me()?.update_discrete_states;
        let mut b = [FMI3_FALSE; 5];
        let mut next = 0.0;
        let [p0, p1, p2, p3, p4] = b.each_mut();
        // SAFETY: a live Model Exchange instance; the six out-pointers are valid.
        let s = unsafe { f(self.c, p0, p1, p2, p3, p4, &mut next) };
        self.check("fmi3UpdateDiscreteStates", s)?;
        let on = |x: fmi3Boolean| x != FMI3_FALSE;
        Ok(DiscreteStates {
            discrete_states_need_update: on(b[0]),
            terminate_simulation: on(b[1]),
            nominals_changed: on(b[2]),
            values_changed: on(b[3]),
            next_event_time: on(b[4]).then_some(next),
        })
    }

    /// fmi3EnterContinuousTimeMode.
    pub fn enter_continuous_time_mode(&mut self) -> Result<(), HostError> {
        let f = self.me()?.enter_continuous_time_mode;
        // SAFETY: a live Model Exchange instance.
        let s = unsafe { f(self.c) };
        self.check("fmi3EnterContinuousTimeMode", s)
    }

    /// fmi3CompletedIntegratorStep (no fmi3SetFMUState before this point): returns
    /// (enterEventMode, terminateSimulation).
    pub fn completed_integrator_step(&mut self) -> Result<(bool, bool), HostError> {
        let f = self.me()?.completed_integrator_step;
        let (mut event, mut stop) = (FMI3_FALSE, FMI3_FALSE);
        // SAFETY: a live Model Exchange instance; both out-pointers are valid.
        let s = unsafe { f(self.c, FMI3_TRUE, &mut event, &mut stop) };
        self.check("fmi3CompletedIntegratorStep", s)?;
        Ok((event != FMI3_FALSE, stop != FMI3_FALSE))
    }

    /// fmi3SetTime.
    pub fn set_time(&mut self, t: f64) -> Result<(), HostError> {
        let f = self.me()?.set_time;
        // SAFETY: a live Model Exchange instance.
        let s = unsafe { f(self.c, t) };
        self.check("fmi3SetTime", s)
    }

    /// fmi3SetContinuousStates.
    pub fn set_continuous_states(&mut self, x: &[f64]) -> Result<(), HostError> {
        let f = self.me()?.set_continuous_states;
        // SAFETY: a live Model Exchange instance; `x` holds x.len() values.
        let s = unsafe { f(self.c, x.as_ptr(), x.len()) };
        self.check("fmi3SetContinuousStates", s)
    }

    fn get_vec(&mut self, call: &str, f: GetVec, out: &mut [f64]) -> Result<(), HostError> {
        // SAFETY: a live Model Exchange instance; `out` holds out.len() values.
        let s = unsafe { f(self.c, out.as_mut_ptr(), out.len()) };
        self.check(call, s)
    }

    fn derivative(
        &mut self,
        call: &str,
        f: Option<Derivative>,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
    ) -> Result<(), HostError> {
        let f = f.ok_or_else(|| {
            HostError(format!("{}: the binary does not export {call}", self.fmu.model_identifier))
        })?;
        // SAFETY: a live instance; each slice holds the length passed with it.
        let s = unsafe {
            f(
                self.c,
                unknowns.as_ptr(),
                unknowns.len(),
                knowns.as_ptr(),
                knowns.len(),
                seed.as_ptr(),
                seed.len(),
                sensitivity.as_mut_ptr(),
                sensitivity.len(),
            )
        };
        self.check(call, s)
    }

    /// fmi3GetDirectionalDerivative: `sensitivity = J seed` (a seed per known, a
    /// sensitivity per unknown), J the partial derivatives of the `unknowns` with respect
    /// to the `knowns` in the current state.
    pub fn get_directional_derivative(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
    ) -> Result<(), HostError> {
        assert_eq!(knowns.len(), seed.len());
        assert_eq!(unknowns.len(), sensitivity.len());
        let f = self.fmu.functions.directional_derivative;
        self.derivative("fmi3GetDirectionalDerivative", f, unknowns, knowns, seed, sensitivity)
    }

    /// fmi3GetAdjointDerivative: `sensitivity = J^T seed` (a seed per unknown, a
    /// sensitivity per known).
    pub fn get_adjoint_derivative(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
    ) -> Result<(), HostError> {
        assert_eq!(unknowns.len(), seed.len());
        assert_eq!(knowns.len(), sensitivity.len());
        let f = self.fmu.functions.adjoint_derivative;
        self.derivative("fmi3GetAdjointDerivative", f, unknowns, knowns, seed, sensitivity)
    }

    /// fmi3GetContinuousStateDerivatives.
    pub fn get_derivatives(&mut self, dx: &mut [f64]) -> Result<(), HostError> {
        let f = self.me()?.get_derivatives;
        self.get_vec("fmi3GetContinuousStateDerivatives", f, dx)
    }

    /// fmi3GetEventIndicators.
    pub fn get_event_indicators(&mut self, z: &mut [f64]) -> Result<(), HostError> {
        let f = self.me()?.get_event_indicators;
        self.get_vec("fmi3GetEventIndicators", f, z)
    }

    /// fmi3GetContinuousStates.
    pub fn get_continuous_states(&mut self, x: &mut [f64]) -> Result<(), HostError> {
        let f = self.me()?.get_continuous_states;
        self.get_vec("fmi3GetContinuousStates", f, x)
    }

    /// fmi3GetNominalsOfContinuousStates.
    pub fn get_nominals_of_continuous_states(&mut self, x: &mut [f64]) -> Result<(), HostError> {
        let f = self.me()?.get_nominals;
        self.get_vec("fmi3GetNominalsOfContinuousStates", f, x)
    }

    fn count(&mut self, call: &str, f: GetCount) -> Result<usize, HostError> {
        let mut n = 0usize;
        // SAFETY: a live Model Exchange instance; `n` is a valid out-pointer.
        let s = unsafe { f(self.c, &mut n) };
        self.check(call, s).map(|_| n)
    }

    /// fmi3GetNumberOfContinuousStates.
    pub fn number_of_continuous_states(&mut self) -> Result<usize, HostError> {
        let f = self.me()?.number_of_continuous_states;
        self.count("fmi3GetNumberOfContinuousStates", f)
    }

    /// fmi3GetNumberOfEventIndicators.
    pub fn number_of_event_indicators(&mut self) -> Result<usize, HostError> {
        let f = self.me()?.number_of_event_indicators;
        self.count("fmi3GetNumberOfEventIndicators", f)
    }
}

/// The clocked Co-Simulation and Scheduled Execution calls ([`Clocked`]).
impl Slave<'_> {
    fn clock_fn<T: Copy>(&self, f: Option<T>, name: &str) -> Result<T, HostError> {
        f.ok_or_else(|| {
            HostError(format!("{}: the binary does not export {name}", self.fmu.model_identifier))
        })
    }

    /// fmi3EnterEventMode of a Co-Simulation instance with Event Mode.
    pub fn enter_event_mode_cs(&mut self) -> Result<(), HostError> {
        let f = self.clock_fn(self.fmu.functions.clocks.enter_event_mode, "fmi3EnterEventMode")?;
        // SAFETY: a live instance.
        let s = unsafe { f(self.c) };
        self.check("fmi3EnterEventMode", s)
    }

    /// fmi3EnterStepMode.
    pub fn enter_step_mode(&mut self) -> Result<(), HostError> {
        let f = self.clock_fn(self.fmu.functions.clocks.enter_step_mode, "fmi3EnterStepMode")?;
        // SAFETY: a live instance.
        let s = unsafe { f(self.c) };
        self.check("fmi3EnterStepMode", s)
    }

    /// fmi3SetClock of the clocks `vr`, each active.
    pub fn activate_clocks(&mut self, vr: &[u32]) -> Result<(), HostError> {
        let f = self.clock_fn(self.fmu.functions.clocks.set_clock, "fmi3SetClock")?;
        let on = [FMI3_TRUE; 8];
        let on = on.get(..vr.len()).ok_or_else(|| HostError("more than 8 clocks at once".into()))?;
        // SAFETY: a live instance; both arrays hold `vr.len()` values.
        let s = unsafe { f(self.c, vr.as_ptr(), vr.len(), on.as_ptr()) };
        self.check("fmi3SetClock", s)
    }

    /// fmi3UpdateDiscreteStates of a Co-Simulation instance in Event Mode.
    pub fn update_discrete_states_cs(&mut self) -> Result<DiscreteStates, HostError> {
        let f =
            self.clock_fn(self.fmu.functions.clocks.update_discrete_states, "fmi3UpdateDiscreteStates")?;
        let mut b = [FMI3_FALSE; 5];
        let mut next = 0.0;
        let [p0, p1, p2, p3, p4] = b.each_mut();
        // SAFETY: a live instance; the six out-pointers are valid.
        let s = unsafe { f(self.c, p0, p1, p2, p3, p4, &mut next) };
        self.check("fmi3UpdateDiscreteStates", s)?;
        let on = |x: fmi3Boolean| x != FMI3_FALSE;
        Ok(DiscreteStates {
            discrete_states_need_update: on(b[0]),
            terminate_simulation: on(b[1]),
            nominals_changed: on(b[2]),
            values_changed: on(b[3]),
            next_event_time: on(b[4]).then_some(next),
        })
    }

    /// fmi3GetIntervalDecimal and fmi3GetShiftDecimal of one clock: (interval, shift).
    pub fn clock_timing(&mut self, vr: u32) -> Result<(f64, f64), HostError> {
        let fi = self.clock_fn(self.fmu.functions.clocks.get_interval_decimal, "fmi3GetIntervalDecimal")?;
        let fs = self.clock_fn(self.fmu.functions.clocks.get_shift_decimal, "fmi3GetShiftDecimal")?;
        let (mut interval, mut qualifier, mut shift) = (0.0, 0, 0.0);
        // SAFETY: a live instance; one value reference and one value of each.
        let s = unsafe { fi(self.c, &vr, 1, &mut interval, &mut qualifier) };
        self.check("fmi3GetIntervalDecimal", s)?;
        // SAFETY: as above.
        let s = unsafe { fs(self.c, &vr, 1, &mut shift) };
        self.check("fmi3GetShiftDecimal", s)?;
        Ok((interval, shift))
    }

    /// fmi3ActivateModelPartition of the clock `vr` at `t`.
    pub fn activate_model_partition(&mut self, vr: u32, t: f64) -> Result<(), HostError> {
        let f =
            self.clock_fn(self.fmu.functions.clocks.activate_model_partition, "fmi3ActivateModelPartition")?;
        // SAFETY: a live instance.
        let s = unsafe { f(self.c, vr, t) };
        self.check("fmi3ActivateModelPartition", s)
    }
}

impl Drop for Slave<'_> {
    fn drop(&mut self) {
        // SAFETY: the instance is live and freed exactly once.
        unsafe { (self.fmu.functions.free)(self.c) };
    }
}
