//! The Co-Simulation step of the instance (FMI 2.0 section 4.2.2, FMI 3.0 section 4.2.1):
//! `doStep` from the instance's time t to t + h, with its checks of the communication
//! point, the step size and the stop time; the model integrates, and a step that fails
//! leaves the instance in Error (FMI 2.0) or Terminated (FMI 3.0). With Event Mode (FMI 3.0,
//! a clocked model) the step is the same: it runs the ticks the importer did not activate
//! ([`super::clocks`]).

use super::{CallResult, FsmState, Instance, Refusal, TIME_TOLERANCE};
use crate::description::{FmiVersion, VarStore};
use crate::fmi2::logger::Category;
use crate::fmi2::model::Model;

/// The Co-Simulation step of an instance, used by `api.rs` and `crate::fmi3::api`.
pub trait CoSimulation {
    /// Logs the call (category Calls: `fmi2DoStep(...)` or `fmi3DoStep(...)`) and steps
    /// from `t` to `t + h`: `Ok((warned, time))` with the instance's time after the step.
    fn do_step(&mut self, t: f64, h: f64) -> Result<(bool, f64), Refusal>;
    /// Whether `fmi3DoStep` may be called now: a Co-Simulation instance in Step Mode
    /// (StepComplete). The refusals are worded by the caller's own checks.
    fn can_step(&self) -> bool;
}

impl<M: Model> CoSimulation for Instance<M> {
    fn do_step(&mut self, t: f64, h: f64) -> Result<(bool, f64), Refusal> {
        // The name in messages, worked out only for one (FMI 3.0's is a look-up).
        let version = self.version;
        let f = move || super::function_name(version, "fmi2DoStep");
        if self.logger.wants(Category::Calls) {
            self.log_step(t, h);
        }
        if !t.is_finite() {
            return Err(Refusal::error(format!(
                "{}: currentCommunicationPoint = {t}; expected a finite number",
                f()
            )));
        }
        if !positive_finite(h) {
            return Err(Refusal::error(format!(
                "{}: communicationStepSize = {h}; expected a finite number > 0",
                f()
            )));
        }
        let now = self.s.time;
        if (t - now).abs() > TIME_TOLERANCE * now.abs().max(1.0) {
            return Err(Refusal::error(format!(
                "{}: expected currentCommunicationPoint = {now:.16} but was {t:.16}",
                f()
            )));
        }
        let end = t + h;
        if !end.is_finite() {
            return Err(Refusal::error(format!("{}: t + h = {end} is not finite", f())));
        }
        if let Some(stop) = self.s.stop_time {
            if end > stop + TIME_TOLERANCE * stop.abs().max(1.0) {
                return Err(Refusal::error(format!(
                    "{}: the step from {t} to {end} goes past the stop time {stop} given in {}",
                    f(),
                    self.n("fmi2SetupExperiment")
                )));
            }
        }
        let Some(model) = self.s.model.as_mut() else {
            return Err(Refusal::error(format!("{}: the model is not initialized", f())));
        };
        // The model advances from its own time to t + h: bound that span, not only h (at a
        // large time a communication point within the tolerance can be far from it).
        // Both finite: the larger without `f64::max`'s NaN cases.
        let d = end - now;
        let span = if d > h { d } else { h };
        model.check_step(span).map_err(|e| {
            Refusal::error(if span > h {
                format!("{}: the step from the FMU's time {now} to t + h = {end} spans {span} s: {e}", f())
            } else {
                format!("{}: communicationStepSize = {h}: {e}", f())
            })
        })?;
        let result = model.do_step(&mut self.s.vars, t, h);
        if matches!(result, Ok(None)) && self.s.vars.computed_reals_finite() {
            self.s.time = end;
            return Ok((false, end));
        }
        let warned = self.step_outcome(result, t, end)?;
        Ok((warned, end))
    }

    fn can_step(&self) -> bool {
        !self.model_exchange && self.s.fsm == FsmState::StepComplete
    }
}

/// `h.is_finite() && h > 0.0` in one comparison of the bits less one: those of the
/// positive finite numbers run from 1 (the smallest subnormal) to `f64::MAX`'s, so less
/// one they are below `f64::MAX`'s bits; +0 wraps to `u64::MAX`, and +infinity, a NaN or
/// any number with the sign bit set (-0 too) stays at or above the bound.
#[inline]
fn positive_finite(h: f64) -> bool {
    h.to_bits().wrapping_sub(1) < f64::MAX.to_bits()
}

impl<M: Model> Instance<M> {
    /// The call in the log (category Calls).
    #[cold]
    #[inline(never)]
    fn log_step(&self, t: f64, h: f64) {
        self.logger.log(
            Category::Calls,
            &format!(
                "{}(currentCommunicationPoint = {t}, communicationStepSize = {h})",
                self.n("fmi2DoStep")
            ),
        );
    }

    /// The outcome of a step from `t` to `end` that warned, failed or left an output that
    /// is not finite.
    #[cold]
    #[inline(never)]
    fn step_outcome(&mut self, result: Result<Option<String>, String>, t: f64, end: f64) -> CallResult {
        let f = self.n("fmi2DoStep");
        let result = result.and_then(|warning| {
            match Self::non_finite(&self.s.vars) {
                // A finite state can still overflow an output (a quantized reading of a huge
                // position): never hand a host a NaN or an infinity with fmi2OK.
                Some((name, x)) => Err(format!("{name} = {x} is not finite")),
                None => Ok(warning),
            }
        });
        match result {
            Ok(None) => {
                self.s.time = end;
                Ok(false)
            }
            Ok(Some(warning)) => {
                self.s.time = end;
                self.logger.log(Category::Warning, &format!("{f} from t = {t}: {warning}"));
                Ok(true)
            }
            Err(e) => {
                let (state, reset, set) = match self.version {
                    FmiVersion::V2 => (FsmState::Error, "fmi2Reset", "fmi2SetFMUstate"),
                    FmiVersion::V3 => (FsmState::Terminated, "fmi3Reset", "fmi3SetFMUState"),
                };
                self.s.fsm = state;
                Err(Refusal::error(format!(
                    "{f} from t = {t}: {e}; the instance is now in the {} state ({reset} or {set} recover it)",
                    state.name(self.version)
                )))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::positive_finite;

    #[test]
    fn positive_finite_is_finite_and_positive() {
        let cases = [
            0.0,
            -0.0,
            f64::MIN_POSITIVE,
            f64::from_bits(1),
            -f64::from_bits(1),
            1e-3,
            -1e-3,
            f64::MAX,
            f64::MIN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            -f64::NAN,
            f64::from_bits(0x7ff0_0000_0000_0001),
            f64::from_bits(u64::MAX),
        ];
        for h in cases {
            assert_eq!(positive_finite(h), h.is_finite() && h > 0.0, "{h:e} ({:#x})", h.to_bits());
        }
    }
}
