//! `WaferStageController`: one of the four control laws of [`crate::control`], run as a
//! sampled-data system inside co-simulation steps (SPEC section 4).
//!
//! Sample k happens at `t_k = t_0 + k T` (k counted as an integer, never accumulated as
//! floating-point time). A doStep from t to t + h executes every sample with
//! `t_k in [t, t + h)`, with the inputs held at their values at t. The command computed at
//! `t_k` becomes the output at `t_{k+1}` (a one-sample computational delay, as on the
//! real-time target): after a step ending at `t + h` the outputs are those of the last
//! sample whose output instant `t_{k+1} <= t + h`. So h = T gives one sample per step,
//! h = 10 T ten samples, and h < T some steps with none.

use super::INSTANT_TOLERANCE;
use crate::control::pid::{Pid, PidParams};
use crate::control::{Command, CommonParams, Controller, Sample, StepError};
use crate::description::wafer_stage_controller::Vars;
use crate::fmi2::model::Model;
use serde::{Deserialize, Serialize};

/// Values of the `algorithm` Enumeration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Algorithm {
    Pid = 1,
    Smc = 2,
    Fosta = 3,
    AnnFsa = 4,
}

impl Algorithm {
    /// From the Enumeration value.
    pub fn from_value(v: i32) -> Result<Self, String> {
        match v {
            1 => Ok(Algorithm::Pid),
            2 => Ok(Algorithm::Smc),
            3 => Ok(Algorithm::Fosta),
            4 => Ok(Algorithm::AnnFsa),
            _ => Err(format!(
                "parameter algorithm = {v} is out of range; expected 1 (PID), 2 (SMC), 3 (FOSTA) or 4 (ANN_FSA)"
            )),
        }
    }

    /// The item name of the Enumeration.
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Pid => "PID",
            Algorithm::Smc => "SMC",
            Algorithm::Fosta => "FOSTA",
            Algorithm::AnnFsa => "ANN_FSA",
        }
    }
}

/// The control law selected by `algorithm`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum AnyController {
    Pid(Pid),
}

impl AnyController {
    /// Builds the controller selected in `vars`, validating its parameters (SPEC 4.7).
    pub fn from_vars(vars: &Vars, warnings: &mut Vec<String>) -> Result<Self, String> {
        let _ = warnings;
        let e = |e: crate::control::ParamError| e.to_string();
        match Algorithm::from_value(vars.algorithm)? {
            Algorithm::Pid => Ok(AnyController::Pid(Pid::new(pid_params(vars)).map_err(e)?)),
            other => Err(format!("algorithm {} is not available", other.name())),
        }
    }

    fn step(&mut self, s: &Sample) -> Result<Command, StepError> {
        match self {
            AnyController::Pid(c) => c.step(s),
        }
    }
}

fn common(vars: &Vars) -> CommonParams {
    CommonParams {
        sample_period: vars.sample_period,
        a_nominal: vars.A_nominal,
        b_nominal: vars.B_nominal,
        current_limit: vars.current_limit,
    }
}

/// PID parameters from the variable store.
pub fn pid_params(vars: &Vars) -> PidParams {
    PidParams {
        common: common(vars),
        crossover_frequency: vars.pid_crossover_frequency,
        feedforward: vars.pid_feedforward,
    }
}

/// The FMU model of the controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerModel {
    controller: AnyController,
    start_time: f64,
    period: f64,
    /// Index of the next sample to execute.
    next_sample: u64,
    /// Output of the last executed sample, due at `t_{k+1}`, not yet published.
    pending: Option<(u64, Command)>,
}

impl ControllerModel {
    fn instant(&self, k: u64) -> f64 {
        self.start_time + k as f64 * self.period
    }

    fn publish(vars: &mut Vars, c: &Command) {
        vars.current = c.current;
        vars.tracking_error = c.tracking_error;
        vars.sliding_variable = c.sliding_variable;
        vars.u_eq = c.u_eq;
        vars.u_st = c.u_st;
        vars.u_nn = c.u_nn;
        vars.nn_estimate = c.nn_estimate;
    }
}

impl Model for ControllerModel {
    type Vars = Vars;

    fn initialize(vars: &mut Vars, start_time: f64, warnings: &mut Vec<String>) -> Result<Self, String> {
        common(vars).validate().map_err(|e| e.to_string())?;
        let controller = AnyController::from_vars(vars, warnings)?;
        vars.pid_kp = pid_params(vars).kp();
        vars.theorem_h2 = vars.rho * vars.rho + vars.rho * (1.0 + vars.h1);
        Self::publish(vars, &Command::default());
        Ok(ControllerModel {
            controller,
            start_time,
            period: vars.sample_period,
            next_sample: 0,
            pending: None,
        })
    }

    fn do_step(&mut self, vars: &mut Vars, t: f64, h: f64) -> Result<(), String> {
        let end = t + h;
        let tol = INSTANT_TOLERANCE * self.period;
        let sample = Sample {
            position_measured: vars.position_measured,
            reference_position: vars.reference_position,
            reference_velocity: vars.reference_velocity,
            reference_acceleration: vars.reference_acceleration,
        };
        while self.instant(self.next_sample) < end - tol {
            let k = self.next_sample;
            let command = self.controller.step(&sample).map_err(|e| format!("sample {k}: {e}"))?;
            self.pending = Some((k + 1, command));
            self.next_sample = k + 1;
        }
        if let Some((due, command)) = self.pending {
            if self.instant(due) <= end + tol {
                Self::publish(vars, &command);
                self.pending = None;
            }
        }
        Ok(())
    }
}
