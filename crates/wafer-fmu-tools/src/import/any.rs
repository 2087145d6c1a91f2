//! An FMU of either FMI version behind one interface: [`AnyFmu::open`] reads the archive's
//! `modelDescription.xml` and loads it with the FMI 2.0 host ([`super::host`]) or the FMI
//! 3.0 host ([`super::host3`]), as its `fmiVersion` says. The masters drive the loop
//! through it, so a folder may hold archives of both versions.

use super::description::{Description, Interface};
use super::host::{self, HostError};
use super::host3;
use crate::description::{Kind, Start};
use std::path::Path;

/// A loaded Co-Simulation FMU of FMI 2.0 or 3.0.
pub enum AnyFmu {
    V2(host::Fmu),
    V3(host3::Fmu),
}

/// One instance of an [`AnyFmu`].
pub enum AnySlave<'a> {
    V2(host::Slave<'a>),
    V3(host3::Slave<'a>),
}

impl AnyFmu {
    /// Loads `archive` with the host of its FMI version: FMI 2.0 (`fmiVersion="2.0"`) or
    /// FMI 3.0 (`fmiVersion="3.0"`); any other version is refused with the one it declares.
    pub fn open(archive: &Path) -> Result<Self, String> {
        Self::open_as(archive, Interface::CoSimulation)
    }

    /// [`AnyFmu::open`] for the interface given (Co-Simulation or Model Exchange).
    pub fn open_as(archive: &Path, interface: Interface) -> Result<Self, String> {
        let (description, _) = Description::read_archive(archive)?;
        if description.is_fmi3() {
            host3::Fmu::open_as(archive, interface).map(AnyFmu::V3)
        } else if description.fmi_version == "2.0" {
            host::Fmu::open_as(archive, interface).map(AnyFmu::V2)
        } else {
            Err(format!(
                "{}: {} is an FMI {:?} FMU; expected FMI 2.0 or 3.0 Co-Simulation (fmiVersion=\"2.0\" or \"3.0\")",
                archive.display(),
                description.model_name,
                description.fmi_version
            ))
        }
    }

    /// What the archive's modelDescription.xml declares.
    pub fn description(&self) -> &Description {
        match self {
            AnyFmu::V2(f) => f.description(),
            AnyFmu::V3(f) => f.description(),
        }
    }

    /// The model identifier.
    pub fn model_identifier(&self) -> &str {
        match self {
            AnyFmu::V2(f) => f.model_identifier(),
            AnyFmu::V3(f) => f.model_identifier(),
        }
    }

    /// The value reference and kind of variable `name`.
    pub fn variable(&self, name: &str) -> Result<(Kind, u32), HostError> {
        match self {
            AnyFmu::V2(f) => f.variable(name),
            AnyFmu::V3(f) => f.variable(name),
        }
    }

    /// The interface the archive was opened for.
    pub fn interface(&self) -> Interface {
        match self {
            AnyFmu::V2(f) => f.interface(),
            AnyFmu::V3(f) => f.interface(),
        }
    }

    /// The value reference of the Real (FMI 2.0) or Float64 (FMI 3.0) variable `name`.
    pub fn real(&self, name: &str) -> Result<u32, HostError> {
        match self {
            AnyFmu::V2(f) => f.real(name),
            AnyFmu::V3(f) => f.real(name),
        }
    }

    /// Instantiates the interface the archive was opened for.
    pub fn instantiate(&self, instance_name: &str, logging_on: bool) -> Result<AnySlave<'_>, HostError> {
        Ok(match self {
            AnyFmu::V2(f) => AnySlave::V2(f.instantiate(instance_name, logging_on)?),
            AnyFmu::V3(f) => AnySlave::V3(f.instantiate(instance_name, logging_on)?),
        })
    }
}

impl AnySlave<'_> {
    /// Enters Initialization Mode for an experiment from `start` (to `stop` if given): FMI
    /// 2.0's fmi2SetupExperiment and fmi2EnterInitializationMode, FMI 3.0's
    /// fmi3EnterInitializationMode.
    pub fn enter_initialization_mode(&mut self, start: f64, stop: Option<f64>) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => {
                s.setup_experiment(start, stop)?;
                s.enter_initialization_mode()
            }
            AnySlave::V3(s) => s.enter_initialization_mode(start, stop),
        }
    }

    pub fn exit_initialization_mode(&mut self) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => s.exit_initialization_mode().map(|_| ()),
            AnySlave::V3(s) => s.exit_initialization_mode(),
        }
    }

    pub fn terminate(&mut self) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => s.terminate(),
            AnySlave::V3(s) => s.terminate(),
        }
    }

    pub fn reset(&mut self) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => s.reset(),
            AnySlave::V3(s) => s.reset(),
        }
    }

    /// Reals (fmi2GetReal) or Float64s (fmi3GetFloat64).
    pub fn get_real(&mut self, vr: &[u32], out: &mut [f64]) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => s.get_real(vr, out),
            AnySlave::V3(s) => s.get_float64(vr, out),
        }
    }

    /// Reals (fmi2SetReal) or Float64s (fmi3SetFloat64).
    pub fn set_real(&mut self, vr: &[u32], values: &[f64]) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => s.set_real(vr, values),
            AnySlave::V3(s) => s.set_float64(vr, values),
        }
    }

    /// Sets a start value or input by name, with the function its declared type needs.
    pub fn set_by_name(&mut self, name: &str, value: Start) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => s.set_by_name(name, value),
            AnySlave::V3(s) => s.set_by_name(name, value),
        }
    }

    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => s.do_step(t, h),
            AnySlave::V3(s) => s.do_step(t, h),
        }
    }

    /// Float32s (fmi3SetFloat32; FMI 3.0 only).
    pub fn set_float32(&mut self, vr: &[u32], values: &[f32]) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => {
                Err(HostError(format!("{}: FMI 2.0 has no Float32", s.fmu().model_identifier())))
            }
            AnySlave::V3(s) => s.set_float32(vr, values),
        }
    }

    /// Float32s (fmi3GetFloat32; FMI 3.0 only).
    pub fn get_float32(&mut self, vr: &[u32], out: &mut [f32]) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => {
                Err(HostError(format!("{}: FMI 2.0 has no Float32", s.fmu().model_identifier())))
            }
            AnySlave::V3(s) => s.get_float32(vr, out),
        }
    }

    /// Model Exchange: enters Event Mode (fmi2EnterEventMode, fmi3EnterEventMode).
    pub fn enter_event_mode(&mut self) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => s.enter_event_mode(),
            AnySlave::V3(s) => s.enter_event_mode(),
        }
    }

    /// Model Exchange: one step of the event iteration (fmi2NewDiscreteStates,
    /// fmi3UpdateDiscreteStates), in FMI 3.0's terms.
    pub fn update_discrete_states(&mut self) -> Result<host3::DiscreteStates, HostError> {
        match self {
            AnySlave::V2(s) => {
                let i = s.new_discrete_states()?;
                let on = |b: wafer_fmu::fmi2::types::fmi2Boolean| b != 0;
                Ok(host3::DiscreteStates {
                    discrete_states_need_update: on(i.newDiscreteStatesNeeded),
                    terminate_simulation: on(i.terminateSimulation),
                    nominals_changed: on(i.nominalsOfContinuousStatesChanged),
                    values_changed: on(i.valuesOfContinuousStatesChanged),
                    next_event_time: on(i.nextEventTimeDefined).then_some(i.nextEventTime),
                })
            }
            AnySlave::V3(s) => s.update_discrete_states(),
        }
    }

    /// Model Exchange: fmi2EnterContinuousTimeMode, fmi3EnterContinuousTimeMode.
    pub fn enter_continuous_time_mode(&mut self) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => s.enter_continuous_time_mode(),
            AnySlave::V3(s) => s.enter_continuous_time_mode(),
        }
    }

    /// Model Exchange: completedIntegratorStep; (enterEventMode, terminateSimulation).
    pub fn completed_integrator_step(&mut self) -> Result<(bool, bool), HostError> {
        match self {
            AnySlave::V2(s) => s.completed_integrator_step(),
            AnySlave::V3(s) => s.completed_integrator_step(),
        }
    }

    /// Model Exchange: setTime.
    pub fn set_time(&mut self, t: f64) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => s.set_time(t),
            AnySlave::V3(s) => s.set_time(t),
        }
    }

    /// Model Exchange: setContinuousStates.
    pub fn set_continuous_states(&mut self, x: &[f64]) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => s.set_continuous_states(x),
            AnySlave::V3(s) => s.set_continuous_states(x),
        }
    }

    /// Model Exchange: fmi2GetDerivatives, fmi3GetContinuousStateDerivatives.
    pub fn get_derivatives(&mut self, dx: &mut [f64]) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => s.get_derivatives(dx),
            AnySlave::V3(s) => s.get_derivatives(dx),
        }
    }

    /// fmi2GetDirectionalDerivative, fmi3GetDirectionalDerivative: `sensitivity = J seed`
    /// (value references of the archive's FMI version).
    pub fn get_directional_derivative(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
    ) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => s.get_directional_derivative(unknowns, knowns, seed, sensitivity),
            AnySlave::V3(s) => s.get_directional_derivative(unknowns, knowns, seed, sensitivity),
        }
    }

    /// fmi3GetAdjointDerivative: `sensitivity = J^T seed` (FMI 3.0 only: FMI 2.0 has none).
    pub fn get_adjoint_derivative(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
    ) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => Err(HostError(format!(
                "{}: FMI 2.0 has no adjoint derivatives; use fmi2GetDirectionalDerivative",
                s.fmu().model_identifier()
            ))),
            AnySlave::V3(s) => s.get_adjoint_derivative(unknowns, knowns, seed, sensitivity),
        }
    }

    /// Model Exchange: getEventIndicators.
    pub fn get_event_indicators(&mut self, z: &mut [f64]) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => s.get_event_indicators(z),
            AnySlave::V3(s) => s.get_event_indicators(z),
        }
    }

    /// Model Exchange: getContinuousStates.
    pub fn get_continuous_states(&mut self, x: &mut [f64]) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => s.get_continuous_states(x),
            AnySlave::V3(s) => s.get_continuous_states(x),
        }
    }

    /// Model Exchange: getNominalsOfContinuousStates.
    pub fn get_nominals_of_continuous_states(&mut self, x: &mut [f64]) -> Result<(), HostError> {
        match self {
            AnySlave::V2(s) => s.get_nominals_of_continuous_states(x),
            AnySlave::V3(s) => s.get_nominals_of_continuous_states(x),
        }
    }

    /// Model Exchange: the number of continuous states and event indicators, as the
    /// instance reports them (FMI 3.0) or the description declares them (FMI 2.0).
    pub fn me_sizes(&mut self) -> Result<(usize, usize), HostError> {
        match self {
            AnySlave::V2(s) => {
                let d = s.fmu().description();
                Ok((d.number_of_continuous_states, d.number_of_event_indicators))
            }
            AnySlave::V3(s) => Ok((s.number_of_continuous_states()?, s.number_of_event_indicators()?)),
        }
    }

    /// The last messages the FMU logged ([`super::Log`]).
    pub fn messages(&self) -> Vec<String> {
        match self {
            AnySlave::V2(s) => s.messages(),
            AnySlave::V3(s) => s.messages(),
        }
    }

    /// The same, joined for an error message.
    pub fn log_text(&self) -> String {
        match self {
            AnySlave::V2(s) => s.log_text(),
            AnySlave::V3(s) => s.log_text(),
        }
    }
}
