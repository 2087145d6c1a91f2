//! The Model Exchange side of the instance (FMI 2.0 chapter 3, FMI 3.0 chapter 3): the
//! calls of Event Mode and Continuous-Time Mode, the discrete-state update at the sensor's
//! time events, and the continuous states, their derivatives and nominals. The state
//! machine, the mask table ([`super::mask`]) and the variable access are shared with
//! Co-Simulation ([`super`]).

use super::{CallResult, FsmState, Instance, Refusal, MAX_STATES};
use crate::description::{FmiVersion, VarStore};
use crate::fmi2::logger::{Category, Logger};
use crate::fmi2::model::Model;

/// The Model Exchange calls of an instance, used by `api.rs` and `crate::fmi3::model_exchange`.
pub trait ModelExchange {
    /// Model Exchange: the number of continuous states.
    fn number_of_states(&self) -> usize;
    fn set_time(&mut self, t: f64) -> CallResult;
    fn set_continuous_states(&mut self, x: &[f64]) -> CallResult;
    fn get_continuous_states(&mut self, x: &mut [f64]) -> CallResult;
    fn get_derivatives(&mut self, dx: &mut [f64]) -> CallResult;
    fn get_nominals(&mut self, nominals: &mut [f64]) -> CallResult;
    fn get_event_indicators(&mut self, n: usize) -> CallResult;
    fn enter_event_mode(&mut self) -> CallResult;
    /// The discrete-state update at an event; the next time event, if any.
    fn new_discrete_states(&mut self) -> Result<Option<f64>, Refusal>;
    fn enter_continuous_time_mode(&mut self) -> CallResult;
    fn completed_integrator_step(&mut self) -> CallResult;
}

impl<M: Model> Instance<M> {
    /// A Model Exchange instance serving the FMI `version` (the model's description
    /// declares its states).
    pub fn model_exchange(logger: Logger, start_vars: M::Vars, version: FmiVersion) -> Result<Self, String> {
        let meta = Self::meta_of();
        if meta.states.is_empty() {
            return Err(format!(
                "{} supports only Co-Simulation ({}), not Model Exchange: it has no continuous states",
                meta.model_identifier,
                match version {
                    FmiVersion::V2 => "fmi2CoSimulation = 1",
                    FmiVersion::V3 => "fmi3InstantiateCoSimulation",
                }
            ));
        }
        if meta.states.len() > MAX_STATES {
            return Err(format!("{} has more than {MAX_STATES} continuous states", meta.model_identifier));
        }
        let mut i = Self::for_version(logger, start_vars, version);
        i.model_exchange = true;
        i.build_rules();
        Ok(i)
    }

    /// Refuses a Model Exchange function on a Co-Simulation instance.
    fn check_model_exchange(&self, function: &str) -> Result<(), Refusal> {
        if self.model_exchange {
            return Ok(());
        }
        Err(Refusal::error(format!(
            "{function}: this instance was instantiated for Co-Simulation; Model Exchange functions need {}",
            match self.version {
                FmiVersion::V2 => "fmi2Instantiate with fmi2ModelExchange",
                FmiVersion::V3 => "fmi3InstantiateModelExchange",
            }
        )))
    }

    /// The model of a Model Exchange instance after initialization.
    fn me_model(&mut self, function: &str) -> Result<(&mut M, &mut M::Vars), Refusal> {
        self.check_model_exchange(function)?;
        match self.s.model.as_mut() {
            Some(m) => Ok((m, &mut self.s.vars)),
            None => Err(Refusal::error(format!("{function}: the model is not initialized"))),
        }
    }

    fn check_count(&self, function: &str, n: usize) -> Result<(), Refusal> {
        let what = match self.version {
            FmiVersion::V2 => "nx",
            FmiVersion::V3 => "nContinuousStates",
        };
        let expected = Self::meta_of().states.len();
        if n != expected {
            return Err(Refusal::error(format!(
                "{function}: {what} = {n}; {} has {expected} continuous states",
                Self::meta_of().model_identifier
            )));
        }
        Ok(())
    }

    /// Model Exchange: hands the model the continuous states held in the variable store
    /// (there a set input leaves them as they were, and fmi2SetReal may have set one) and
    /// recomputes the continuous outputs and locals.
    pub(super) fn me_refresh_from_store(&mut self, function: &str) -> CallResult {
        let t = self.s.time;
        let meta = Self::meta_of();
        let n = meta.states.len();
        let mut x = [0.0; MAX_STATES];
        for (xi, &(state, _)) in x.iter_mut().zip(meta.states) {
            *xi = self.s.vars.get_real(meta.variables[state].vr).unwrap_or(f64::NAN);
        }
        let (model, vars) = self.me_model(function)?;
        model.set_states(vars, t, &x[..n]).map_err(|e| Refusal::error(format!("{function}: {e}")))?;
        if let Some((name, x)) = Self::non_finite(&self.s.vars) {
            return Err(Refusal::error(format!("{function}: {name} = {x} is not finite")));
        }
        self.s.dirty = false;
        Ok(false)
    }

    /// Model Exchange: recomputes the continuous outputs and locals from the model's states
    /// at the current time and the current inputs; the outputs are then fresh (`dirty`
    /// false) until the time changes.
    pub(super) fn me_refresh(&mut self, function: &str) -> CallResult {
        let t = self.s.time;
        let n = Self::meta_of().states.len();
        let (model, vars) = self.me_model(function)?;
        let mut x = [0.0; MAX_STATES];
        model.states(&mut x[..n]).map_err(|e| Refusal::error(format!("{function}: {e}")))?;
        model.set_states(vars, t, &x[..n]).map_err(|e| Refusal::error(format!("{function}: {e}")))?;
        if let Some((name, x)) = Self::non_finite(&self.s.vars) {
            return Err(Refusal::error(format!("{function}: {name} = {x} is not finite at t = {t}")));
        }
        self.s.dirty = false;
        Ok(false)
    }

    /// fmi2SetContinuousStates refused with `e`: the states `before` set again at time `t`
    /// (the outputs as they were), the refusal worded.
    #[cold]
    #[inline(never)]
    fn refuse_states(&mut self, f: &str, t: f64, before: &[f64], e: String) -> CallResult {
        if let Some(model) = self.s.model.as_mut() {
            if model.set_states(&mut self.s.vars, t, before).is_ok()
                && Self::non_finite(&self.s.vars).is_none()
            {
                self.s.dirty = false;
            }
        }
        Err(Refusal::error(format!("{f}: {e}; the states are unchanged")))
    }
}

impl<M: Model> ModelExchange for Instance<M> {
    fn number_of_states(&self) -> usize {
        Self::meta_of().states.len()
    }

    fn set_time(&mut self, t: f64) -> CallResult {
        let f = self.n("fmi2SetTime");
        self.me_model(f)?;
        if !t.is_finite() {
            return Err(Refusal::error(format!("{f}: time = {t}; expected a finite number")));
        }
        // No stop-time check: a variable-step solver evaluates past the stop time and
        // interpolates back. The outputs of the new time are computed when read (a solver
        // sets the states next, which computes them anyway): a time that makes one
        // non-finite is refused by the call that reads it.
        if t != self.s.time {
            self.s.time = t;
            self.s.dirty = true;
        }
        Ok(false)
    }

    fn set_continuous_states(&mut self, x: &[f64]) -> CallResult {
        let f = self.n("fmi2SetContinuousStates");
        self.me_model(f)?;
        self.check_count(f, x.len())?;
        let meta = Self::meta_of();
        for (&xi, &(state, _)) in x.iter().zip(meta.states) {
            if !xi.is_finite() {
                return Err(Refusal::error(format!(
                    "{f}: {} = {xi} is not finite; expected a finite number",
                    meta.variables[state].name
                )));
            }
        }
        let t = self.s.time;
        let n = x.len();
        let (model, vars) = self.me_model(f)?;
        // The states held, set again should the new ones be refused (the outputs
        // [`Model::set_states`] writes follow from the time, the states and the inputs).
        let mut before = [0.0; MAX_STATES];
        model.states(&mut before[..n]).map_err(|e| Refusal::error(format!("{f}: {e}")))?;
        let r = model.set_states(vars, t, x);
        match r.map_err(|e| e.to_string()).and_then(|()| match Self::non_finite(&self.s.vars) {
            Some((name, v)) => Err(format!("{name} = {v} is not finite")),
            None => Ok(()),
        }) {
            Ok(()) => {
                self.s.dirty = false;
                Ok(false)
            }
            Err(e) => self.refuse_states(f, t, &before[..n], e),
        }
    }

    fn get_continuous_states(&mut self, x: &mut [f64]) -> CallResult {
        let f = self.n("fmi2GetContinuousStates");
        self.check_model_exchange(f)?;
        self.check_count(f, x.len())?;
        if self.s.fsm == FsmState::InitializationMode {
            self.refresh(f)?;
        }
        let (model, _) = self.me_model(f)?;
        model.states(x).map_err(|e| Refusal::error(format!("{f}: {e}")))?;
        Ok(false)
    }

    fn get_derivatives(&mut self, dx: &mut [f64]) -> CallResult {
        let f = self.n("fmi2GetDerivatives");
        self.check_model_exchange(f)?;
        self.check_count(f, dx.len())?;
        // FMI 3.0 also asks for the derivatives in Initialization Mode; after a new time
        // the outputs they are made of are computed first.
        self.refresh(f)?;
        let (model, vars) = self.me_model(f)?;
        let mut out = [0.0; MAX_STATES];
        let out = &mut out[..dx.len()];
        model.derivatives(vars, out).map_err(|e| Refusal::error(format!("{f}: {e}")))?;
        let meta = Self::meta_of();
        for (&d, &(_, der)) in out.iter().zip(meta.states) {
            if !d.is_finite() {
                return Err(Refusal::error(format!(
                    "{f}: {} = {d} is not finite at t = {}",
                    meta.variables[der].name, self.s.time
                )));
            }
        }
        dx.copy_from_slice(out);
        Ok(false)
    }

    /// The states' `nominal` of the description (1.0 where it declares none), in every
    /// state: they do not change.
    fn get_nominals(&mut self, nominals: &mut [f64]) -> CallResult {
        let f = self.n("fmi2GetNominalsOfContinuousStates");
        self.check_model_exchange(f)?;
        self.check_count(f, nominals.len())?;
        let meta = Self::meta_of();
        for (n, &(state, _)) in nominals.iter_mut().zip(meta.states) {
            *n = meta.variables[state].nominal.unwrap_or(1.0);
        }
        Ok(false)
    }

    fn get_event_indicators(&mut self, n: usize) -> CallResult {
        let f = self.n("fmi2GetEventIndicators");
        self.check_model_exchange(f)?;
        if n != 0 {
            let (what, declared) = match self.version {
                FmiVersion::V2 => ("ni", "numberOfEventIndicators=\"0\""),
                FmiVersion::V3 => ("nEventIndicators", "no <EventIndicator> in the ModelStructure"),
            };
            return Err(Refusal::error(format!(
                "{f}: {what} = {n}; {} has no event indicators ({declared}: time events only); expected 0",
                Self::meta_of().model_identifier
            )));
        }
        Ok(false)
    }

    fn enter_event_mode(&mut self) -> CallResult {
        let f = self.n("fmi2EnterEventMode");
        self.me_model(f)?;
        self.refresh(f)?;
        self.s.fsm = FsmState::EventMode;
        Ok(false)
    }

    fn new_discrete_states(&mut self) -> Result<Option<f64>, Refusal> {
        let f = self.n("fmi2NewDiscreteStates");
        self.me_model(f)?;
        self.refresh(f)?;
        let (model, vars) = self.me_model(f)?;
        let before = vars.clone();
        model.update_discrete(vars).map_err(|e| Refusal::error(format!("{f}: {e}")))?;
        if let Some((name, x)) = Self::non_finite(&self.s.vars) {
            self.s.vars = before;
            return Err(Refusal::error(format!("{f}: {name} = {x} is not finite")));
        }
        // A time event must lie after the current time (at a time too large for the event
        // spacing to be representable there is none).
        let now = self.s.time;
        let next = self.s.model.as_ref().and_then(|m| m.next_event_time()).filter(|&t| t > now);
        if self.logger.wants(Category::Calls) {
            let text = match next {
                Some(t) => format!("{f} at t = {now}: the next time event is at t = {t}"),
                None => format!("{f} at t = {now}: there is no further time event"),
            };
            self.logger.log(Category::Calls, &text);
        }
        Ok(next)
    }

    fn enter_continuous_time_mode(&mut self) -> CallResult {
        self.me_model(self.n("fmi2EnterContinuousTimeMode"))?;
        self.s.fsm = FsmState::ContinuousTimeMode;
        Ok(false)
    }

    fn completed_integrator_step(&mut self) -> CallResult {
        self.me_model(self.n("fmi2CompletedIntegratorStep"))?;
        Ok(false)
    }
}
