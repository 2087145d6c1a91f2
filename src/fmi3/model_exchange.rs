//! The FMI 3.0 Model Exchange functions (FMI 3.0, chapter 3) of the models with continuous
//! states (those whose description declares `state`): instantiation, Event Mode and
//! Continuous-Time Mode, the discrete-state update with the next time event, time and
//! continuous states, their derivatives and nominals, and the (zero) event indicators.
//!
//! The instance and its state machine are the FMI 2.0 Model Exchange ones
//! ([`crate::fmi2::instance`]: one instance, the same [`crate::fmi2::model::Model`]
//! methods); these functions translate FMI 3.0's calls to them. The allowed states are the
//! standard's (the Reference FMUs' masks, [`mask`]): fmi3ExitInitializationMode enters
//! Event Mode, fmi3EnterContinuousTimeMode leaves it, fmi3EnterEventMode returns from
//! Continuous-Time Mode. Every function refuses a Co-Simulation instance with fmi3Error
//! and a message naming the interface, and a model without continuous states cannot be
//! instantiated for Model Exchange. A refused call leaves the instance in Terminated
//! (section 2.3.1), as in Co-Simulation.
//!
//! fmi3EnterEventMode and fmi3UpdateDiscreteStates also serve Co-Simulation with Event Mode
//! (a clocked model, `crate::fmi2::instance`'s `clocks.rs`). Directional and adjoint
//! derivatives are in [`super::api`] (for the models that declare them). Not provided
//! (fmi3Error with a message): fmi3EvaluateDiscreteStates.

#![allow(unsafe_code, non_snake_case, clippy::missing_safety_doc)]

use super::api::{call, create, instantiate_as};
use super::types::*;
use crate::description::ModelMeta;
use crate::fmi2::api::{null, register, slice, slice_mut};
use crate::fmi2::instance::{mask, CallResult, Component, Refusal};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::ptr;

/// The refusal of a Model Exchange function called with a Co-Simulation instance.
fn not_model_exchange(function: &str) -> Refusal {
    Refusal::error(format!(
        "{function}: a Model Exchange function; this instance was instantiated for Co-Simulation (fmi3InstantiateCoSimulation). Model Exchange needs fmi3InstantiateModelExchange, which the models with continuous states provide ({})",
        models_with_states()
    ))
}

/// The model identifiers of this binary's models with continuous states.
fn models_with_states() -> String {
    let ids: Vec<&str> =
        ModelMeta::all().iter().filter(|m| !m.states.is_empty()).map(|m| m.model_identifier).collect();
    if ids.is_empty() {
        "none".into()
    } else {
        ids.join(", ")
    }
}

/// The boundary of a Model Exchange function: a Co-Simulation instance is refused first,
/// then the state is checked against `allowed`.
fn me_call(
    c: fmi3Instance,
    function: &'static str,
    allowed: mask::Mask,
    f: impl FnOnce(&mut dyn Component) -> CallResult,
) -> fmi3Status {
    call(c, function, mask::ANY, |i| {
        if !i.is_model_exchange() {
            return Err(not_model_exchange(function));
        }
        i.check_state(function, allowed)?;
        f(i)
    })
}

/// The array of `n` continuous-state values at `p` (NULL is refused even with n = 0: the
/// count is checked against the model's states after it).
unsafe fn states_in<'a>(
    p: *const fmi3Float64,
    n: usize,
    function: &str,
    what: &str,
) -> Result<&'a [f64], Refusal> {
    if p.is_null() {
        return Err(null(function, what));
    }
    // SAFETY: non-NULL; the host promises `n` values at `p`.
    unsafe { slice(p, n, function, what) }
}

/// The output array of `n` continuous-state values at `p`, as [`states_in`].
unsafe fn states_out<'a>(
    p: *mut fmi3Float64,
    n: usize,
    function: &str,
    what: &str,
) -> Result<&'a mut [f64], Refusal> {
    if p.is_null() {
        return Err(null(function, what));
    }
    // SAFETY: non-NULL; the host promises `n` writable values at `p`.
    unsafe { slice_mut(p, n, function, what) }
}

// ---------------------------------------------------------------- instantiation

fn instantiate(
    name: fmi3String,
    token: fmi3String,
    resource_path: fmi3String,
    logging_on: bool,
    env: fmi3InstanceEnvironment,
    log: fmi3LogMessageCallback,
) -> Option<Box<dyn Component>> {
    let f = "fmi3InstantiateModelExchange";
    let check = |meta: &'static ModelMeta| {
        if !meta.states.is_empty() {
            return Ok(());
        }
        Err(format!(
            "{} has no continuous states, so it provides no ModelExchange interface (no <ModelExchange> element in its modelDescription.xml); use fmi3InstantiateCoSimulation (Model Exchange: {})",
            meta.model_identifier,
            models_with_states()
        ))
    };
    instantiate_as(
        f,
        (name, token, resource_path),
        logging_on,
        (env, log),
        check,
        |meta, logger, start, name| create(f, meta, logger, start, true, (name, env, log)),
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateModelExchange(
    instanceName: fmi3String,
    instantiationToken: fmi3String,
    resourcePath: fmi3String,
    _visible: fmi3Boolean,
    loggingOn: fmi3Boolean,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: fmi3LogMessageCallback,
) -> fmi3Instance {
    let r = catch_unwind(AssertUnwindSafe(|| {
        instantiate(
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
            super::api::log_instantiation_panic(
                "fmi3InstantiateModelExchange",
                &*p,
                instanceName,
                instanceEnvironment,
                logMessage,
            );
            ptr::null_mut()
        }
    }
}

// ---------------------------------------------------------------- modes and events

#[no_mangle]
pub extern "C" fn fmi3EnterEventMode(c: fmi3Instance) -> fmi3Status {
    call(c, "fmi3EnterEventMode", mask::ANY, |i| {
        let f = "fmi3EnterEventMode";
        if !i.is_model_exchange() {
            // Co-Simulation: with Event Mode (a clocked model), from Step Mode; refused, with
            // the reason, without it (`Clocks`).
            return i.enter_event_mode_cs();
        }
        i.check_state(f, mask::ENTER_EVENT_MODE3)?;
        i.enter_event_mode()
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3UpdateDiscreteStates(
    c: fmi3Instance,
    discreteStatesNeedUpdate: *mut fmi3Boolean,
    terminateSimulation: *mut fmi3Boolean,
    nominalsOfContinuousStatesChanged: *mut fmi3Boolean,
    valuesOfContinuousStatesChanged: *mut fmi3Boolean,
    nextEventTimeDefined: *mut fmi3Boolean,
    nextEventTime: *mut fmi3Float64,
) -> fmi3Status {
    call(c, "fmi3UpdateDiscreteStates", mask::ANY, |i| {
        let f = "fmi3UpdateDiscreteStates";
        for (p, what) in [
            (discreteStatesNeedUpdate as *const u8, "discreteStatesNeedUpdate"),
            (terminateSimulation as *const u8, "terminateSimulation"),
            (nominalsOfContinuousStatesChanged as *const u8, "nominalsOfContinuousStatesChanged"),
            (valuesOfContinuousStatesChanged as *const u8, "valuesOfContinuousStatesChanged"),
            (nextEventTimeDefined as *const u8, "nextEventTimeDefined"),
            (nextEventTime as *const u8, "nextEventTime"),
        ] {
            if p.is_null() {
                return Err(null(f, what));
            }
        }
        let next = if i.is_model_exchange() {
            i.check_state(f, mask::NEW_DISCRETE_STATES)?;
            // One update settles the sample and hold: no further iteration, no state reset.
            i.new_discrete_states()?
        } else {
            // Co-Simulation with Event Mode: the partitions of the clocks set active (refused
            // without Event Mode); the clocks are input clocks, so the FMU announces no time
            // event of its own.
            i.update_clocked()?;
            None
        };
        // SAFETY: all six checked non-NULL above; the host promises writable values.
        unsafe {
            *discreteStatesNeedUpdate = FMI3_FALSE;
            *terminateSimulation = FMI3_FALSE;
            *nominalsOfContinuousStatesChanged = FMI3_FALSE;
            *valuesOfContinuousStatesChanged = FMI3_FALSE;
            *nextEventTimeDefined = if next.is_some() { FMI3_TRUE } else { FMI3_FALSE };
            *nextEventTime = next.unwrap_or(0.0);
        }
        Ok(false)
    })
}

#[no_mangle]
pub extern "C" fn fmi3EnterContinuousTimeMode(c: fmi3Instance) -> fmi3Status {
    me_call(c, "fmi3EnterContinuousTimeMode", mask::ENTER_CONTINUOUS_TIME_MODE, |i| {
        i.enter_continuous_time_mode()
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3CompletedIntegratorStep(
    c: fmi3Instance,
    _noSetFMUStatePriorToCurrentPoint: fmi3Boolean,
    enterEventMode: *mut fmi3Boolean,
    terminateSimulation: *mut fmi3Boolean,
) -> fmi3Status {
    me_call(c, "fmi3CompletedIntegratorStep", mask::COMPLETED_INTEGRATOR_STEP, |i| {
        let f = "fmi3CompletedIntegratorStep";
        if enterEventMode.is_null() {
            return Err(null(f, "enterEventMode"));
        }
        if terminateSimulation.is_null() {
            return Err(null(f, "terminateSimulation"));
        }
        i.completed_integrator_step()?;
        // No step events: the only events are the sensor's time events.
        // SAFETY: both checked non-NULL above; the host promises writable values.
        unsafe {
            *enterEventMode = FMI3_FALSE;
            *terminateSimulation = FMI3_FALSE;
        }
        Ok(false)
    })
}

// ---------------------------------------------------------------- time and states

#[no_mangle]
pub extern "C" fn fmi3SetTime(c: fmi3Instance, time: fmi3Float64) -> fmi3Status {
    me_call(c, "fmi3SetTime", mask::SET_TIME, |i| i.set_time(time))
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetContinuousStates(
    c: fmi3Instance,
    continuousStates: *const fmi3Float64,
    nContinuousStates: usize,
) -> fmi3Status {
    me_call(c, "fmi3SetContinuousStates", mask::SET_CONTINUOUS_STATES, |i| {
        let f = "fmi3SetContinuousStates";
        // SAFETY: see `states_in`.
        let x = unsafe { states_in(continuousStates, nContinuousStates, f, "continuousStates[]")? };
        i.set_continuous_states(x)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetContinuousStates(
    c: fmi3Instance,
    continuousStates: *mut fmi3Float64,
    nContinuousStates: usize,
) -> fmi3Status {
    me_call(c, "fmi3GetContinuousStates", mask::GET_CONTINUOUS3, |i| {
        let f = "fmi3GetContinuousStates";
        // SAFETY: see `states_out`.
        let x = unsafe { states_out(continuousStates, nContinuousStates, f, "continuousStates[]")? };
        i.get_continuous_states(x)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetContinuousStateDerivatives(
    c: fmi3Instance,
    derivatives: *mut fmi3Float64,
    nContinuousStates: usize,
) -> fmi3Status {
    me_call(c, "fmi3GetContinuousStateDerivatives", mask::GET_CONTINUOUS3, |i| {
        let f = "fmi3GetContinuousStateDerivatives";
        // SAFETY: see `states_out`.
        let dx = unsafe { states_out(derivatives, nContinuousStates, f, "derivatives[]")? };
        i.get_derivatives(dx)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetNominalsOfContinuousStates(
    c: fmi3Instance,
    nominals: *mut fmi3Float64,
    nContinuousStates: usize,
) -> fmi3Status {
    me_call(c, "fmi3GetNominalsOfContinuousStates", mask::GET_NOMINALS3, |i| {
        let f = "fmi3GetNominalsOfContinuousStates";
        // SAFETY: see `states_out`.
        let out = unsafe { states_out(nominals, nContinuousStates, f, "nominals[]")? };
        i.get_nominals(out)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetEventIndicators(
    c: fmi3Instance,
    eventIndicators: *mut fmi3Float64,
    nEventIndicators: usize,
) -> fmi3Status {
    me_call(c, "fmi3GetEventIndicators", mask::GET_CONTINUOUS3, |i| {
        let f = "fmi3GetEventIndicators";
        // SAFETY: `slice_mut` refuses NULL with a non-zero count.
        unsafe { slice_mut(eventIndicators, nEventIndicators, f, "eventIndicators[]")? };
        i.get_event_indicators(nEventIndicators)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetNumberOfEventIndicators(
    c: fmi3Instance,
    nEventIndicators: *mut usize,
) -> fmi3Status {
    me_call(c, "fmi3GetNumberOfEventIndicators", mask::ANY, |_| {
        if nEventIndicators.is_null() {
            return Err(null("fmi3GetNumberOfEventIndicators", "nEventIndicators"));
        }
        // Time events only.
        // SAFETY: checked non-NULL above; the host promises a writable value.
        unsafe { *nEventIndicators = 0 };
        Ok(false)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetNumberOfContinuousStates(
    c: fmi3Instance,
    nContinuousStates: *mut usize,
) -> fmi3Status {
    me_call(c, "fmi3GetNumberOfContinuousStates", mask::ANY, |i| {
        if nContinuousStates.is_null() {
            return Err(null("fmi3GetNumberOfContinuousStates", "nContinuousStates"));
        }
        // SAFETY: checked non-NULL above; the host promises a writable value.
        unsafe { *nContinuousStates = i.number_of_states() };
        Ok(false)
    })
}
