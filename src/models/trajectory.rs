//! `ScanTrajectory`: the closed-form scan reference of [`crate::trajectory`]; every
//! communication point gets the exact sample r(t), r'(t), r''(t), r'''(t).

use crate::description::scan_trajectory::Vars;
use crate::fmi2::model::Model;
use crate::trajectory::{Trajectory, TrajectoryParams};
use serde::{Deserialize, Serialize};

/// The FMU model of the scan reference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryModel {
    trajectory: Trajectory,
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
        let m = TrajectoryModel { trajectory };
        m.write(vars, start_time);
        Ok(m)
    }

    fn do_step(&mut self, vars: &mut Vars, t: f64, h: f64) -> Result<Option<String>, String> {
        self.write(vars, t + h);
        Ok(None)
    }
}
