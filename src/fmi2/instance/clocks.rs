//! Clocked execution of an instance (FMI 3.0, section 2.2.8), for the models whose
//! description declares clocks (`ModelMeta::clocks`: the controller's constant periodic
//! input clock `sample`, ticking at `t_k = t_start + k T` with `T` its `sample_period`).
//!
//! Two interfaces use the clocks, each with the state machine the standard draws:
//!
//! * **Co-Simulation with Event Mode** (`fmi3InstantiateCoSimulation` with `eventModeUsed
//!   = true`, section 4.2): `fmi3ExitInitializationMode` enters Event Mode. At a tick the
//!   importer is in Event Mode (`fmi3EnterEventMode` from Step Mode), activates the clock
//!   (`fmi3SetClock`), sets the clocked inputs, calls `fmi3UpdateDiscreteStates`, which runs
//!   the clock's model partition (one sample of the controller), reads the outputs and goes
//!   back to Step Mode (`fmi3EnterStepMode`). `fmi3DoStep` is the step without Event Mode:
//!   it runs, inside the step and with the inputs held, every tick in it that the importer
//!   did not activate. So an importer that enters Event Mode but does not drive the clock
//!   (a container runtime that knows no clocks) gets the controller without clocks, and one
//!   that activates every tick gets each sample at its tick with the inputs set there.
//! * **Scheduled Execution** (`fmi3InstantiateScheduledExecution`, section 5.2):
//!   `fmi3ExitInitializationMode` enters Clock Activation Mode, where
//!   `fmi3ActivateModelPartition(clock, t)` runs the partition of the tick at `t`, with the
//!   inputs set before it; the outputs are read after it.
//!
//! Either way the partition is [`Model::activate_clock`], the computation of a sample
//! inside `fmi3DoStep`: the three interfaces give the same values bit for bit. A tick is
//! activated once, in order: an activation at another time than the next tick (within the
//! model's tolerance, [`Tick`]; a tick that went by in a step has run there) is refused
//! with the tick's index and instant, and so is a clock set twice before its update.
//!
//! A constant clock's interval is the value of its interval parameter that the description
//! states (the start value, or the exporter's override in the archive's resources);
//! `fmi3ExitInitializationMode` refuses another value set by the importer, and
//! `fmi3SetInterval*`/`fmi3SetShift*` are refused. Without Event Mode (`eventModeUsed =
//! false`) the clocks are not used: the model samples inside `fmi3DoStep`, as an FMI 2.0
//! instance does.

use super::{mask, CallResult, Component, FsmState, Instance, Refusal};
use crate::description::{decimal_fraction, fmi3_vr, ClockMeta, VarStore};
use crate::fmi2::logger::Category;
use crate::fmi2::model::{Model, Tick};

/// Whether an instance uses its model's clocks, and through which interface.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clocking {
    /// Co-Simulation without Event Mode, Model Exchange, FMI 2.0: the clocks are not used.
    Off,
    /// FMI 3.0 Co-Simulation with `eventModeUsed = true`.
    EventMode,
    /// FMI 3.0 Scheduled Execution.
    Scheduled,
}

/// A constant clock's timing as `fmi3GetInterval*` and `fmi3GetShift*` report it (with the
/// qualifier `fmi3IntervalUnchanged`, the only one a constant clock has).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockTiming {
    /// The interval T [s].
    pub interval: f64,
    /// The shift of the first tick after the start time [s].
    pub shift: f64,
    /// The interval as `(counter, resolution)` when that fraction is exact
    /// (`supportsFraction`); the shift is then `(0, resolution)`.
    pub fraction: Option<(u64, u64)>,
}

/// The clock functions of an instance, used by `crate::fmi3::api`.
pub trait Clocks {
    fn clocking(&self) -> Clocking;
    /// Makes a new Co-Simulation instance use its model's clocks (fmi3InstantiateCoSimulation
    /// with `eventModeUsed = true`, fmi3InstantiateScheduledExecution); refused for a model
    /// without clocks.
    fn use_clocking(&mut self, clocking: Clocking) -> Result<(), String>;
    /// fmi3EnterEventMode in Co-Simulation: from Step Mode to Event Mode.
    fn enter_event_mode_cs(&mut self) -> CallResult;
    /// fmi3EnterStepMode: from Event Mode to Step Mode.
    fn enter_step_mode(&mut self) -> CallResult;
    /// fmi3SetClock: activates the clocks whose value is non-zero at the current time.
    fn set_clocks(&mut self, function: &str, vr: &[u32], values: &[u8]) -> CallResult;
    /// fmi3GetClock: whether each clock is active (set and not yet updated).
    fn get_clocks(&self, function: &str, vr: &[u32], out: &mut [u8]) -> CallResult;
    /// fmi3UpdateDiscreteStates in Co-Simulation with Event Mode: runs the partitions of
    /// the active clocks.
    fn update_clocked(&mut self) -> CallResult;
    /// fmi3ActivateModelPartition: runs the partition of the clock `vr` at its tick `t`.
    fn activate_model_partition(&mut self, vr: u32, t: f64) -> CallResult;
    /// The timing of the clock with FMI 3.0 value reference `vr`.
    fn clock_timing(&self, function: &str, vr: u32) -> Result<ClockTiming, Refusal>;
    /// fmi3SetInterval*, fmi3SetShift*: refused for a constant clock, with what names it.
    fn set_clock_timing(&self, function: &str, vr: &[u32]) -> CallResult;
}

impl<M: Model> Instance<M> {
    /// The clock of FMI 3.0 value reference `vr`, or the refusal naming what `vr` is.
    fn clock_of(function: &str, vr: u32) -> Result<(usize, &'static ClockMeta), Refusal> {
        let meta = Self::meta_of();
        if let Some(c) = meta.clock_fmi3(vr) {
            return Ok(c);
        }
        let what = match meta.lookup_fmi3(vr) {
            Some(crate::description::Fmi3Ref::Time) => "time, a Float64 variable".to_string(),
            Some(crate::description::Fmi3Ref::Var(v)) => format!("{}, a {} variable", v.name, v.fmi3_type()),
            _ => "unknown".to_string(),
        };
        Err(Refusal::error(if meta.clocks.is_empty() {
            format!("{function}: value reference {vr} is {what}; {} has no clocks", meta.model_identifier)
        } else {
            let clocks: Vec<String> = meta
                .clocks
                .iter()
                .enumerate()
                .map(|(j, c)| format!("{} ({})", fmi3_vr::clock(j), c.name))
                .collect();
            format!(
                "{function}: value reference {vr} is {what}, not a clock; {}'s clocks: {}",
                meta.model_identifier,
                clocks.join(", ")
            )
        }))
    }

    /// The constant interval of clock `j`: its interval parameter's start value.
    fn clock_interval(&self, j: usize) -> f64 {
        let p = &Self::meta_of().variables[Self::meta_of().clocks[j].interval];
        self.start_vars.get_real(p.vr).unwrap_or(f64::NAN)
    }

    /// fmi3ExitInitializationMode with clocks: every interval parameter still has the value
    /// the description gives the constant clock.
    pub(super) fn check_clock_intervals(&self, vars: &M::Vars) -> Result<(), Refusal> {
        let meta = Self::meta_of();
        for (j, c) in meta.clocks.iter().enumerate() {
            let p = &meta.variables[c.interval];
            let (set, declared) = (vars.get_real(p.vr).unwrap_or(f64::NAN), self.clock_interval(j));
            if set.to_bits() != declared.to_bits() {
                return Err(Refusal::error(format!(
                    "{}: {} = {set} s, but the clock {} is constant with intervalDecimal = {declared} s in modelDescription.xml; \
                     with the clock (eventModeUsed = true or Scheduled Execution) {} is the clock's interval: export the FMU with {} = {set} \
                     (its configuration), or leave {} at {declared}",
                    self.n("fmi2ExitInitializationMode"),
                    p.name,
                    c.name,
                    p.name,
                    p.name,
                    p.name
                )));
            }
        }
        Ok(())
    }

    /// Whether `t` is the next tick of clock `j`; the refusal says which tick is next.
    fn check_tick(&self, function: &str, j: usize, t: f64) -> Result<(), Refusal> {
        let name = Self::meta_of().clocks[j].name;
        let model = self.s.model.as_ref();
        let Some(Tick { index, at, tolerance }) = model.and_then(|m| m.next_tick(j)) else {
            return Err(Refusal::error(format!("{function}: the model is not initialized")));
        };
        if (t - at).abs() <= tolerance {
            return Ok(());
        }
        let interval = self.clock_interval(j);
        Err(Refusal::error(if t < at {
            format!(
                "{function}: clock {name} activated at t = {t}, before its next tick {index} at t = {at}; \
                 each tick t_k = t_start + k T (T = {interval} s) is activated once, in order{}",
                if index > 0 { format!(", and tick {} has run", index - 1) } else { String::new() }
            )
        } else {
            format!(
                "{function}: clock {name} activated at t = {t}, but its tick {index} at t = {at} was not activated; \
                 the importer activates every tick t_k = t_start + k T (T = {interval} s) in turn"
            )
        }))
    }

    /// Runs the partition of clock `j` at the current time, with the checks of a step's
    /// outcome: a failure or an output that is not finite ends the instance in Terminated.
    fn run_partition(&mut self, function: &str, j: usize) -> CallResult {
        let Some(model) = self.s.model.as_mut() else {
            return Err(Refusal::error(format!("{function}: the model is not initialized")));
        };
        let result = model.activate_clock(&mut self.s.vars, j);
        if result.is_ok() && self.s.vars.computed_reals_finite() {
            return Ok(false);
        }
        let e = match result {
            Err(e) => e,
            Ok(()) => match Self::non_finite(&self.s.vars) {
                Some((name, x)) => format!("{name} = {x} is not finite"),
                None => return Ok(false),
            },
        };
        self.s.fsm = FsmState::Terminated;
        Err(Refusal::error(format!(
            "{function} at t = {}: clock {}: {e}; the instance is now in the Terminated state (fmi3Reset or fmi3SetFMUState recover it)",
            self.s.time,
            Self::meta_of().clocks[j].name
        )))
    }

    /// The refusal of a clock or Event Mode function on an instance that does not use the
    /// clocks: a model without any (no Event Mode in Co-Simulation either), a Model Exchange
    /// instance, or one instantiated with `eventModeUsed = false`.
    fn clocks_unused(&self, function: &str) -> Refusal {
        let meta = Self::meta_of();
        Refusal::error(if meta.clocks.is_empty() {
            format!(
                "{function}: {} has no clocks and no Event Mode (hasEventMode=\"false\"): fmi3ExitInitializationMode enters Step Mode and fmi3DoStep never needs event handling",
                meta.model_identifier
            )
        } else if self.model_exchange {
            format!("{function}: this Model Exchange instance does not use the clocks")
        } else {
            format!(
                "{function}: this instance was instantiated with eventModeUsed = false: {} samples inside fmi3DoStep and its clocks are not used \
                 (instantiate with eventModeUsed = true, or with fmi3InstantiateScheduledExecution, to drive them)",
                meta.model_identifier
            )
        })
    }
}

impl<M: Model> Clocks for Instance<M> {
    fn clocking(&self) -> Clocking {
        self.clocking
    }

    fn use_clocking(&mut self, clocking: Clocking) -> Result<(), String> {
        let meta = Self::meta_of();
        if clocking != Clocking::Off && meta.clocks.is_empty() {
            return Err(format!(
                "{} has no clocks, so no {} (hasEventMode=\"false\", no <ScheduledExecution> element in its modelDescription.xml)",
                meta.model_identifier,
                match clocking {
                    Clocking::Scheduled => "Scheduled Execution interface",
                    _ => "Event Mode in Co-Simulation; instantiate with eventModeUsed = false",
                }
            ));
        }
        self.clocking = clocking;
        self.build_rules();
        Ok(())
    }

    fn enter_event_mode_cs(&mut self) -> CallResult {
        let f = "fmi3EnterEventMode";
        if self.clocking != Clocking::EventMode {
            return Err(self.clocks_unused(f));
        }
        self.check_state(f, mask::ENTER_EVENT_MODE_CS)?;
        self.s.fsm = FsmState::EventMode;
        Ok(false)
    }

    fn enter_step_mode(&mut self) -> CallResult {
        let f = "fmi3EnterStepMode";
        if self.clocking != Clocking::EventMode {
            return Err(self.clocks_unused(f));
        }
        self.check_state(f, mask::ENTER_STEP_MODE)?;
        if self.s.active_clocks != 0 {
            let j = self.s.active_clocks.trailing_zeros() as usize;
            return Err(Refusal::error(format!(
                "{f}: clock {} is active at t = {} and its partition has not run; call fmi3UpdateDiscreteStates before fmi3EnterStepMode",
                Self::meta_of().clocks[j].name,
                self.s.time
            )));
        }
        self.s.fsm = FsmState::StepComplete;
        Ok(false)
    }

    fn set_clocks(&mut self, function: &str, vr: &[u32], values: &[u8]) -> CallResult {
        if self.clocking != Clocking::EventMode {
            return Err(self.clocks_unused(function));
        }
        self.check_state(function, mask::SET_CLOCK)?;
        // Everything is checked first: a refused call changes nothing.
        let mut activate = 0u32;
        for (&r, &on) in vr.iter().zip(values) {
            let (j, c) = Self::clock_of(function, r)?;
            let bit = 1u32 << j;
            if on == 0 {
                if self.s.active_clocks & bit != 0 {
                    return Err(Refusal::error(format!(
                        "{function}: clock {} cannot be deactivated (canBeDeactivated=\"false\")",
                        c.name
                    )));
                }
                continue;
            }
            if (self.s.active_clocks | activate) & bit != 0 {
                return Err(Refusal::error(format!(
                    "{function}: clock {} is already active at t = {}; a clock is activated once per tick, and fmi3UpdateDiscreteStates runs it",
                    c.name, self.s.time
                )));
            }
            self.check_tick(function, j, self.s.time)?;
            activate |= bit;
        }
        self.s.active_clocks |= activate;
        if activate != 0 && self.logger.wants(Category::Calls) {
            self.logger.log(Category::Calls, &format!("{function}: clocks activated at t = {}", self.s.time));
        }
        Ok(false)
    }

    fn get_clocks(&self, function: &str, vr: &[u32], out: &mut [u8]) -> CallResult {
        for &r in vr {
            Self::clock_of(function, r)?;
        }
        for (o, &r) in out.iter_mut().zip(vr) {
            let j = r - fmi3_vr::CLOCKS;
            *o = u8::from(self.s.active_clocks & (1 << j) != 0);
        }
        Ok(false)
    }

    fn update_clocked(&mut self) -> CallResult {
        let f = "fmi3UpdateDiscreteStates";
        if self.clocking != Clocking::EventMode {
            return Err(self.clocks_unused(f));
        }
        self.check_state(f, mask::NEW_DISCRETE_STATES)?;
        while self.s.active_clocks != 0 {
            let j = self.s.active_clocks.trailing_zeros() as usize;
            // A clock active during the update is deactivated by the FMU (section 4.2.2).
            self.s.active_clocks &= !(1 << j);
            self.run_partition(f, j)?;
        }
        Ok(false)
    }

    fn activate_model_partition(&mut self, vr: u32, t: f64) -> CallResult {
        let f = "fmi3ActivateModelPartition";
        if self.clocking != Clocking::Scheduled {
            return Err(Refusal::error(format!(
                "{f}: a Scheduled Execution function; this instance was instantiated for {} (fmi3InstantiateScheduledExecution provides it)",
                if self.model_exchange { "Model Exchange" } else { "Co-Simulation" }
            )));
        }
        self.check_state(f, mask::ACTIVATE_MODEL_PARTITION)?;
        let (j, _) = Self::clock_of(f, vr)?;
        if !t.is_finite() {
            return Err(Refusal::error(format!("{f}: activationTime = {t}; expected a finite number")));
        }
        if let Some(stop) = self.s.stop_time {
            if t > stop + super::TIME_TOLERANCE * stop.abs().max(1.0) {
                return Err(Refusal::error(format!(
                    "{f}: activationTime = {t} is past the stop time {stop} given in fmi3EnterInitializationMode"
                )));
            }
        }
        self.check_tick(f, j, t)?;
        if self.logger.wants(Category::Calls) {
            self.logger.log(Category::Calls, &format!("{f}(clockReference = {vr}, activationTime = {t})"));
        }
        self.s.time = t;
        self.run_partition(f, j)
    }

    fn clock_timing(&self, function: &str, vr: u32) -> Result<ClockTiming, Refusal> {
        let (j, _) = Self::clock_of(function, vr)?;
        let interval = self.clock_interval(j);
        Ok(ClockTiming { interval, shift: 0.0, fraction: decimal_fraction(interval) })
    }

    fn set_clock_timing(&self, function: &str, vr: &[u32]) -> CallResult {
        let Some(&r) = vr.first() else { return Ok(false) };
        let (j, c) = Self::clock_of(function, r)?;
        Err(Refusal::error(format!(
            "{function}: clock {} is constant (intervalVariability=\"constant\"): its interval {} s and shift 0 s are those of modelDescription.xml and cannot be set",
            c.name,
            self.clock_interval(j)
        )))
    }
}
