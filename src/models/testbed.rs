//! `WaferStageTestbed`: trajectory, controller and plant composed in one FMU.
//!
//! The three component models are the same [`Model`]s as in their own FMUs; this model
//! only exchanges their signals every `step` seconds exactly as the native master
//! (`master/mod.rs` of the `wafer-fmu-tools` package) does through the C API (Jacobi):
//!
//! ```text
//! at t_n = t_0 + n h:  r, r', r'' <- trajectory;  y, p <- plant;  u <- controller
//!                      controller inputs <- (y, r, r', r''),  plant input <- u
//!                      step trajectory, controller, plant from t_n to t_{n+1}
//! ```
//!
//! so its error trace equals the three FMUs connected by the native master, bit for bit.
//! (The plant's `acceleration` output, which the loop does not read, is not evaluated here:
//! [`PlantModel::advance`] with [`Acceleration::Unread`].)
//! Running metrics over every internal point (t_0 included): `rms_error`, `peak_error`,
//! `current_rms`. A doStep must span a whole number of internal steps; it may span the whole
//! scan, so one `simulate_fmu` call with a large output interval runs at native speed.
//! When |e| exceeds `divergence_limit`, or a component fails, `diverged` becomes true, the
//! loop stops and doStep returns fmi2Warning: a sweep records such a run instead of losing it.

use super::plant::Acceleration;
use super::{scan_trajectory, wafer_stage_controller, wafer_stage_plant, wafer_stage_testbed::Vars};
use super::{ControllerModel, PlantModel, TrajectoryModel};
use crate::fmi2::model::Model;
use serde::{Deserialize, Serialize};

/// The composed loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TestbedModel {
    trajectory: (TrajectoryModel, scan_trajectory::Vars),
    controller: (ControllerModel, wafer_stage_controller::Vars),
    plant: (PlantModel, wafer_stage_plant::Vars),
    start_time: f64,
    step: f64,
    /// Index of the current internal point (fixed-width in the FMU state).
    #[serde(with = "postcard::fixint::le")]
    point: u64,
    sum_e2: f64,
    sum_u2: f64,
    #[serde(with = "postcard::fixint::le")]
    count: u64,
}

impl TestbedModel {
    /// Reads the outputs at the current point, updates the metrics and the testbed's
    /// outputs (the RMS values: [`TestbedModel::write_rms`]); returns the tracking error.
    fn observe(&mut self, vars: &mut Vars) -> f64 {
        let (tv, cv, pv) = (&self.trajectory.1, &self.controller.1, &self.plant.1);
        let e = pv.position_measured - tv.position;
        let u = cv.current;
        self.sum_e2 += e * e;
        self.sum_u2 += u * u;
        self.count += 1;
        vars.reference_position = tv.position;
        vars.position_measured = pv.position_measured;
        vars.position = pv.position;
        vars.tracking_error = e;
        vars.current = u;
        vars.peak_error = vars.peak_error.max(e.abs());
        e
    }

    /// `rms_error` and `current_rms` over the points observed so far: written once when a
    /// doStep returns (the same values as at every point, without two square roots per
    /// internal step).
    fn write_rms(&self, vars: &mut Vars) {
        let n = self.count as f64;
        vars.rms_error = (self.sum_e2 / n).sqrt();
        vars.current_rms = (self.sum_u2 / n).sqrt();
    }

    /// One exchange and step of the three components from internal point `self.point`.
    fn advance(&mut self) -> Result<(), String> {
        let t = self.start_time + self.point as f64 * self.step;
        let h = self.step;
        let (tv, cv, pv) = (&self.trajectory.1, &mut self.controller.1, &mut self.plant.1);
        cv.position_measured = pv.position_measured;
        cv.reference_position = tv.position;
        cv.reference_velocity = tv.velocity;
        cv.reference_acceleration = tv.acceleration;
        pv.current = cv.current;
        self.trajectory.0.do_step(&mut self.trajectory.1, t, h).map_err(|e| format!("trajectory: {e}"))?;
        self.controller.0.do_step(&mut self.controller.1, t, h).map_err(|e| format!("controller: {e}"))?;
        self.plant
            .0
            .advance(&mut self.plant.1, t, h, Acceleration::Unread)
            .map_err(|e| format!("plant: {e}"))?;
        self.point += 1;
        Ok(())
    }
}

impl Model for TestbedModel {
    type Vars = Vars;

    fn initialize(vars: &mut Vars, start_time: f64, warnings: &mut Vec<String>) -> Result<Self, String> {
        let mut tv = scan_trajectory::Vars::default();
        let mut cv = wafer_stage_controller::Vars::default();
        let mut pv = wafer_stage_plant::Vars::default();
        vars.write_trajectory(&mut tv);
        vars.write_controller(&mut cv);
        vars.write_plant(&mut pv);
        let mut w = Vec::new();
        let trajectory = TrajectoryModel::initialize(&mut tv, start_time, &mut w)
            .map_err(|e| format!("trajectory.{e}"))?;
        let controller = ControllerModel::initialize(&mut cv, start_time, &mut w)
            .map_err(|e| format!("controller.{e}"))?;
        let plant = PlantModel::initialize(&mut pv, start_time, &mut w).map_err(|e| format!("plant.{e}"))?;
        warnings.extend(w);
        vars.read_trajectory(&tv);
        vars.read_controller(&cv);
        vars.read_plant(&pv);
        vars.peak_error = 0.0;
        vars.diverged = false;
        let mut m = TestbedModel {
            trajectory: (trajectory, tv),
            controller: (controller, cv),
            plant: (plant, pv),
            start_time,
            step: vars.step,
            point: 0,
            sum_e2: 0.0,
            sum_u2: 0.0,
            count: 0,
        };
        m.observe(vars);
        m.write_rms(vars);
        Ok(m)
    }

    /// A whole number of internal steps, at most 10^8 of them.
    fn check_step(&self, h: f64) -> Result<(), String> {
        let n = (h / self.step).round();
        if n < 1.0 || (n * self.step - h).abs() > 1e-9 * self.step.max(h) {
            return Err(format!("not a whole multiple of the internal step = {} s", self.step));
        }
        if n > 1e8 {
            return Err(format!("more than 10^8 internal steps of {} s; split it", self.step));
        }
        Ok(())
    }

    fn check_restored(&self, vars: &Vars) -> Result<(), String> {
        self.trajectory.0.check_restored(&self.trajectory.1)?;
        self.controller.0.check_restored(&self.controller.1)?;
        self.plant.0.check_restored(&self.plant.1)?;
        if self.step.to_bits() != vars.step.to_bits() || !self.start_time.is_finite() {
            return Err(format!("testbed: internal step {} s; expected step = {} s", self.step, vars.step));
        }
        crate::control::require_finite_state(
            "testbed",
            &[("sum of e^2", self.sum_e2), ("sum of u^2", self.sum_u2)],
        )
    }

    fn do_step(&mut self, vars: &mut Vars, t: f64, h: f64) -> Result<Option<String>, String> {
        if vars.diverged {
            return Ok(Some("the loop diverged earlier; the outputs hold their last values".into()));
        }
        // Tunable component parameters (e.g. plant.disturbance_amplitude) reach the components.
        vars.write_trajectory(&mut self.trajectory.1);
        vars.write_controller(&mut self.controller.1);
        vars.write_plant(&mut self.plant.1);
        let target = self.point + (h / self.step).round() as u64;
        while self.point < target {
            let result = self.advance();
            let e = match result {
                Ok(()) => self.observe(vars),
                Err(msg) => {
                    vars.diverged = true;
                    self.write_rms(vars);
                    return Ok(Some(format!("the loop stopped at t = {}: {msg}", t)));
                }
            };
            if !(e.abs() <= vars.divergence_limit) {
                vars.diverged = true;
                self.write_rms(vars);
                let at = self.start_time + self.point as f64 * self.step;
                return Ok(Some(format!(
                    "the loop diverged at t = {at}: |tracking_error| = {} m exceeds divergence_limit = {} m",
                    e.abs(),
                    vars.divergence_limit
                )));
            }
        }
        self.write_rms(vars);
        Ok(None)
    }
}
