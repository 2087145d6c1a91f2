//! `ScanTrajectory`: the closed-form scan reference of [`crate::trajectory`]; every
//! communication point gets the exact sample r(t), r'(t), r''(t), r'''(t).
//!
//! A communication point within [`INSTANT_TOLERANCE`](super::INSTANT_TOLERANCE) periods of
//! the grid `t_0 + k T` (`sample_period`) is evaluated at that grid instant, computed from
//! the integer k: masters that keep time as n h, as a running sum of h or on a nanosecond
//! grid get the same samples, bit for bit. Points off the grid are evaluated where they are.

use super::grid_instant;
use crate::fmi2::model::Model;
use crate::models::scan_trajectory::Vars;
use crate::trajectory::{Trajectory, TrajectoryParams};
use serde::{Deserialize, Serialize};

/// The FMU model of the scan reference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryModel {
    trajectory: Trajectory,
    start_time: f64,
    period: f64,
}

impl TrajectoryModel {
    /// The parameters held in the variable store.
    pub fn params(vars: &Vars) -> Result<TrajectoryParams, String> {
        let cycles = u32::try_from(vars.cycles)
            .ok()
            .filter(|&c| c >= 1)
            .ok_or_else(|| format!("parameter cycles = {} is out of range; expected >= 1", vars.cycles))?;
        Ok(TrajectoryParams {
            scan_length: vars.scan_length,
            scan_velocity: vars.scan_velocity,
            max_acceleration: vars.max_acceleration,
            max_jerk: vars.max_jerk,
            dwell_time: vars.dwell_time,
            cycles,
        })
    }

    fn write(&self, vars: &mut Vars, t: f64) {
        let r = self.trajectory.eval(t);
        vars.position = r.position;
        vars.velocity = r.velocity;
        vars.acceleration = r.acceleration;
        vars.jerk = r.jerk;
    }
}

impl Model for TrajectoryModel {
    type Vars = Vars;

    fn initialize(vars: &mut Vars, start_time: f64, _warnings: &mut Vec<String>) -> Result<Self, String> {
        let trajectory = Trajectory::new(Self::params(vars)?).map_err(|e| e.to_string())?;
        vars.duration = trajectory.duration();
        vars.move_time = trajectory.move_time();
        if !(vars.sample_period.is_finite() && vars.sample_period > 0.0) {
            return Err(format!(
                "parameter sample_period = {} is out of range; expected a finite number > 0",
                vars.sample_period
            ));
        }
        let m = TrajectoryModel { trajectory, start_time, period: vars.sample_period };
        m.write(vars, start_time);
        Ok(m)
    }

    fn check_restored(&self, vars: &Vars) -> Result<(), String> {
        let fresh = Trajectory::new(*self.trajectory.params()).map_err(|e| format!("trajectory: {e}"))?;
        if fresh != self.trajectory {
            return Err("trajectory: its profile is not the one its parameters give".into());
        }
        if Self::params(vars)? != *self.trajectory.params() {
            return Err("trajectory: its parameters differ from the restored variables".into());
        }
        if !(self.period.is_finite() && self.period > 0.0 && self.start_time.is_finite()) {
            return Err(format!(
                "trajectory: sample_period = {}, start time = {}; expected a finite period > 0 and a finite start",
                self.period, self.start_time
            ));
        }
        Ok(())
    }

    fn do_step(&mut self, vars: &mut Vars, t: f64, h: f64) -> Result<Option<String>, String> {
        self.write(vars, grid_instant(t + h, self.start_time, self.period));
        Ok(None)
    }
}
