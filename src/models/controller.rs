//! `WaferStageController`: one of the four control laws of [`crate::control`], run as a
//! sampled-data system inside co-simulation steps (`docs/model.md` §4.1).
//!
//! Sample k happens at `t_k = t_0 + k T` (k counted as an integer, never accumulated as
//! floating-point time). A doStep from t to t + h executes every sample with
//! `t_k in [t, t + h)`, with the inputs held at their values at t. The command computed at
//! `t_k` becomes the output at `t_{k+1}` (a one-sample computational delay, as on the
//! real-time target). The rule, for every step pattern (shorter or longer than T, not a
//! multiple of T, variable, starting or ending between sample instants, after a rollback
//! with fmi2SetFMUstate): at every communication point t the outputs are those of the
//! latest sample k whose command is due, `t_{k+1} <= t`. So h = T gives one sample per step,
//! h = 10 T ten samples, h < T some steps with none, and a step of 1.5 T from 0 ends with
//! sample 0's command visible (sample 1's is due at 2 T).
//!
//! A communication point within [`INSTANT_TOLERANCE`] periods of a sample instant is that
//! instant, so a master's rounding of time (t = n h, t accumulated by adding h, a nanosecond
//! grid) changes no computed value.
//!
//! In FMI 3.0 the samples are also the ticks of the constant periodic input clock `sample`
//! (interval T, no shift): with Event Mode or in Scheduled Execution the importer activates
//! tick k at t_k, the inputs set at it are sample k's, and the outputs read after it are
//! those of sample k - 1, as at the communication point t_k here; a doStep runs, as above,
//! the samples whose ticks were not activated (`docs/model.md` §4.1).

use super::INSTANT_TOLERANCE;
use crate::control::ann_fsa::{AnnFsa, AnnFsaParams};
use crate::control::fosta::{Fosta, FostaParams};
use crate::control::pid::{Pid, PidParams};
use crate::control::smc::{Smc, SmcParams};
use crate::control::{Command, CommonParams, Controller, ParamError, Sample, StepError};
use crate::fmi2::model::{Model, Tick};
use crate::models::wafer_stage_controller::Vars;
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
    Smc(Smc),
    Fosta(Fosta),
    AnnFsa(Box<AnnFsa>),
}

impl AnyController {
    /// Builds the controller selected in `vars`, validating its parameters
    /// (`docs/model.md` §4.9).
    /// Gains of ANN-FSA outside Theorem 1 (the paper's h2 = 30) give a warning.
    pub fn from_vars(vars: &Vars, warnings: &mut Vec<String>) -> Result<Self, String> {
        let e = |e: ParamError| e.to_string();
        Ok(match Algorithm::from_value(vars.algorithm)? {
            Algorithm::Pid => AnyController::Pid(Pid::new(pid_params(vars)).map_err(e)?),
            Algorithm::Smc => AnyController::Smc(Smc::new(smc_params(vars)).map_err(e)?),
            Algorithm::Fosta => AnyController::Fosta(Fosta::new(fosta_params(vars)).map_err(e)?),
            Algorithm::AnnFsa => {
                let p = ann_fsa_params(vars);
                let c = AnnFsa::new(p).map_err(e)?;
                if let Some(w) = p.theorem_warning() {
                    warnings.push(format!("ANN_FSA: {w} (the paper's experiment uses h2 = 30)"));
                }
                AnyController::AnnFsa(Box::new(c))
            }
        })
    }

    fn step(&mut self, s: &Sample) -> Result<Command, StepError> {
        match self {
            AnyController::Pid(c) => c.step(s),
            AnyController::Smc(c) => c.step(s),
            AnyController::Fosta(c) => c.step(s),
            AnyController::AnnFsa(c) => c.step(s),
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

/// SMC parameters from the variable store.
pub fn smc_params(vars: &Vars) -> SmcParams {
    SmcParams {
        common: common(vars),
        lambda: vars.smc_lambda,
        gain: vars.smc_gain,
        boundary_layer: vars.smc_boundary_layer,
    }
}

/// FOSTA parameters from the variable store.
pub fn fosta_params(vars: &Vars) -> FostaParams {
    FostaParams {
        common: common(vars),
        length_unit: vars.length_unit,
        eta: vars.eta,
        sig_exponent: vars.sig_exponent,
        alpha1: vars.alpha1,
        alpha2: vars.alpha2,
        h1: vars.h1,
        h2: vars.h2,
        ..FostaParams::default()
    }
}

/// ANN-FSA parameters from the variable store.
pub fn ann_fsa_params(vars: &Vars) -> AnnFsaParams {
    AnnFsaParams {
        rho: vars.rho,
        gamma: vars.gamma,
        nn_width: vars.nn_width,
        kappa: vars.kappa,
        nn_input_scale_z: vars.nn_input_scale_z,
        nn_input_scale_dz: vars.nn_input_scale_dz,
        dz_filter_cutoff: vars.dz_filter_cutoff,
        w_max: vars.w_max,
        leakage: vars.leakage,
        ..AnnFsaParams::with_fosta(fosta_params(vars))
    }
}

/// The FMU model of the controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerModel {
    controller: AnyController,
    start_time: f64,
    period: f64,
    /// Index of the next sample to execute (fixed-width in the FMU state, so that its
    /// serialized size does not change over time).
    #[serde(with = "postcard::fixint::le")]
    next_sample: u64,
    /// Output of the last executed sample, due at `t_{k+1}` (`pending_due`), while
    /// `has_pending`.
    pending: Command,
    #[serde(with = "postcard::fixint::le")]
    pending_due: u64,
    has_pending: bool,
}

impl ControllerModel {
    fn instant(&self, k: u64) -> f64 {
        self.start_time + k as f64 * self.period
    }

    /// Sample `next_sample` with the inputs `sample`: the previous sample's command is due
    /// at this sample's instant and becomes the output (unless a later command replaces it
    /// before the outputs are read), and this sample's command is due at the next one. The
    /// one computation of a sample, inside a step and at a tick of the clock `sample`.
    #[inline]
    fn run_sample(&mut self, vars: &mut Vars, sample: &Sample) -> Result<(), String> {
        let k = self.next_sample;
        if self.has_pending {
            Self::publish(vars, &self.pending);
            self.has_pending = false;
        }
        match self.controller.step(sample) {
            Ok(command) => self.pending = command,
            Err(e) => return Err(format!("sample {k}: {e}")),
        }
        self.pending_due = k + 1;
        self.has_pending = true;
        self.next_sample = k + 1;
        Ok(())
    }

    /// The inputs as sampled now.
    fn sample_of(vars: &Vars) -> Sample {
        Sample {
            position_measured: vars.position_measured,
            reference_position: vars.reference_position,
            reference_velocity: vars.reference_velocity,
            reference_acceleration: vars.reference_acceleration,
        }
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
        vars.theorem_h2 = crate::control::ann_fsa::theorem_h2(vars.rho, vars.h1);
        // The outputs keep their start values (initial="exact", 0 unless the host set them)
        // until the first sample's output instant.
        Ok(ControllerModel {
            controller,
            start_time,
            period: vars.sample_period,
            next_sample: 0,
            pending: Command::default(),
            pending_due: 0,
            has_pending: false,
        })
    }

    /// At most 10^7 samples per communication step.
    fn check_step(&self, h: f64) -> Result<(), String> {
        let max = 1e7 * self.period;
        if h > max {
            return Err(format!("longer than {max} s (10^7 samples); split it into shorter steps"));
        }
        Ok(())
    }

    fn check_restored(&self, vars: &Vars) -> Result<(), String> {
        let c = &self.controller;
        let (algorithm, params_match) = match c {
            AnyController::Pid(x) => (Algorithm::Pid, *x.params() == pid_params(vars)),
            AnyController::Smc(x) => (Algorithm::Smc, *x.params() == smc_params(vars)),
            AnyController::Fosta(x) => (Algorithm::Fosta, *x.params() == fosta_params(vars)),
            AnyController::AnnFsa(x) => (Algorithm::AnnFsa, *x.params() == ann_fsa_params(vars)),
        };
        if algorithm as i32 != vars.algorithm {
            return Err(format!(
                "controller: the law is {} but the restored algorithm = {}",
                algorithm.name(),
                vars.algorithm
            ));
        }
        if !params_match {
            return Err(format!(
                "controller: the {} parameters differ from the restored variables",
                algorithm.name()
            ));
        }
        match c {
            AnyController::Pid(x) => x.check_restored(),
            AnyController::Smc(x) => x.check_restored(),
            AnyController::Fosta(x) => x.check_restored(),
            AnyController::AnnFsa(x) => x.check_restored(),
        }?;
        if self.period.to_bits() != vars.sample_period.to_bits() || !self.start_time.is_finite() {
            return Err(format!(
                "controller: period {} s and start time {}; expected sample_period = {} s and a finite start",
                self.period, self.start_time, vars.sample_period
            ));
        }
        if self.has_pending && self.pending_due != self.next_sample {
            return Err(format!(
                "controller: a pending command due at sample {} while the next sample is {}",
                self.pending_due, self.next_sample
            ));
        }
        crate::control::check_command(&self.pending).map_err(|e| format!("controller: pending command: {e}"))
    }

    fn do_step(&mut self, vars: &mut Vars, t: f64, h: f64) -> Result<Option<String>, String> {
        let end = t + h;
        let tol = INSTANT_TOLERANCE * self.period;
        // The instant of the next sample, worked out once per sample.
        let mut next_at = self.instant(self.next_sample);
        // The work is bounded from the controller's own sample clock (a restored state
        // carries it), not only by h.
        let behind = (end - next_at) / self.period;
        if !(behind <= 1e7 + 1.0) {
            return Err(format!(
                "the controller's next sample {} is at {next_at} s, {behind} sample periods before t + h = {end}",
                self.next_sample,
            ));
        }
        let sample = Self::sample_of(vars);
        while next_at < end - tol {
            self.run_sample(vars, &sample)?;
            next_at = self.instant(self.next_sample);
        }
        if self.has_pending {
            // Due at the next sample (as every command of a step and of a checked restored
            // state): its instant is known.
            let due_at =
                if self.pending_due == self.next_sample { next_at } else { self.instant(self.pending_due) };
            if due_at <= end + tol {
                Self::publish(vars, &self.pending);
                self.has_pending = false;
            }
        }
        Ok(None)
    }

    /// The clock `sample` ticks at every sample instant t_k; its tick k is sample k.
    fn next_tick(&self, _clock: usize) -> Option<Tick> {
        let k = self.next_sample;
        Some(Tick { index: k, at: self.instant(k), tolerance: INSTANT_TOLERANCE * self.period })
    }

    /// Tick k of `sample`: sample k with the inputs set at it. The outputs are then those of
    /// sample k - 1 (due at t_k), as at the communication point t_k without clocks.
    fn activate_clock(&mut self, vars: &mut Vars, _clock: usize) -> Result<(), String> {
        let sample = Self::sample_of(vars);
        self.run_sample(vars, &sample)
    }
}
