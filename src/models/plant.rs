//! `WaferStagePlant`: [`crate::plant::Plant`] with the current and external force held
//! over each communication step, integrated to exactly `t + h`.

use crate::fmi2::model::Model;
use crate::models::wafer_stage_plant::Vars;
use crate::models::INSTANT_TOLERANCE;
use crate::plant::{Integrator, Plant, PlantParams};
use serde::{Deserialize, Serialize};

/// The FMU model of the stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantModel {
    plant: Plant,
}

impl PlantModel {
    /// The parameters held in the variable store.
    pub fn params(vars: &Vars) -> Result<PlantParams, String> {
        let noise_seed = u64::try_from(vars.noise_seed).map_err(|_| {
            format!("parameter noise_seed = {} is out of range; expected >= 0", vars.noise_seed)
        })?;
        Ok(PlantParams {
            mass: vars.mass,
            force_constant: vars.force_constant,
            viscous_friction: vars.viscous_friction,
            coulomb_friction: vars.coulomb_friction,
            coulomb_velocity: vars.coulomb_velocity,
            cogging_force: vars.cogging_force,
            ripple_factor: vars.ripple_factor,
            magnet_pitch: vars.magnet_pitch,
            cable_force: vars.cable_force,
            cable_stiffness: vars.cable_stiffness,
            disturbance_amplitude: vars.disturbance_amplitude,
            disturbance_frequency: vars.disturbance_frequency,
            current_limit: vars.current_limit,
            sensor_resolution: vars.sensor_resolution,
            sensor_noise: vars.sensor_noise,
            noise_seed,
            sensor_period: vars.sensor_period,
            integrator: Integrator::from_value(vars.integrator)?,
            integrator_step: vars.integrator_step,
            integrator_tolerance: vars.integrator_tolerance,
            initial_position: vars.initial_position,
            initial_velocity: vars.initial_velocity,
        })
    }

    fn write(&mut self, vars: &mut Vars) {
        self.write_continuous(vars);
        vars.position_measured = self.plant.measured_position();
    }

    /// The outputs and locals that follow from the state and the inputs.
    fn write_continuous(&mut self, vars: &mut Vars) {
        vars.position = self.plant.position();
        vars.velocity = self.plant.velocity();
        vars.applied_current = self.plant.applied_current();
        vars.acceleration = self.plant.current_acceleration();
    }

    /// Model Exchange: the index k of the last sensor instant t_0 + k T_s at or before the
    /// plant's time (within the instants' tolerance).
    fn sample_index(&self) -> (f64, bool) {
        let ts = self.plant.params().sensor_period;
        let u = (self.plant.time() - self.plant.start_time()) / ts;
        let k = (u + INSTANT_TOLERANCE).floor();
        (k, (u - u.round()).abs() <= INSTANT_TOLERANCE)
    }
}

impl Model for PlantModel {
    type Vars = Vars;

    fn initialize(vars: &mut Vars, start_time: f64, _warnings: &mut Vec<String>) -> Result<Self, String> {
        let mut plant = Plant::new(Self::params(vars)?, start_time).map_err(|e| e.to_string())?;
        plant.set_inputs(vars.current, vars.external_force);
        let mut m = PlantModel { plant };
        m.write(vars);
        Ok(m)
    }

    /// At most 10^7 grid steps (RK4 substeps) per communication step; DOPRI5's steps are
    /// at least 1e-4 of the call's span, so its work is bounded too.
    fn check_step(&self, h: f64) -> Result<(), String> {
        let max = 1e7 * self.plant.params().integrator_step;
        if h > max {
            return Err(format!("longer than {max} s (10^7 integrator_step); split it into shorter steps"));
        }
        Ok(())
    }

    fn check_restored(&self, vars: &Vars) -> Result<(), String> {
        let p = self.plant.params();
        p.validate().map_err(|e| format!("plant: {e}"))?;
        // The disturbance is tunable: the store holds the value the next step will use.
        let mut from_vars = Self::params(vars)?;
        from_vars.disturbance_amplitude = p.disturbance_amplitude;
        from_vars.disturbance_frequency = p.disturbance_frequency;
        if from_vars != *p {
            return Err("plant: its parameters differ from the restored variables".into());
        }
        crate::control::require_finite_state(
            "plant",
            &[
                ("position", self.plant.position()),
                ("velocity", self.plant.velocity()),
                ("time", self.plant.time()),
            ],
        )
    }

    fn do_step(&mut self, vars: &mut Vars, t: f64, h: f64) -> Result<Option<String>, String> {
        self.plant.set_inputs(vars.current, vars.external_force);
        self.plant.set_disturbance(vars.disturbance_amplitude, vars.disturbance_frequency);
        // The work is bounded from the plant's own clock (a restored state carries it).
        let span = t + h - self.plant.time();
        if !(span <= 1e7 * self.plant.params().integrator_step) {
            return Err(format!(
                "the plant's clock is at {} s, {span} s before t + h = {}: more than 10^7 integrator_step",
                self.plant.time(),
                t + h
            ));
        }
        if !self.plant.advance_to_finite(t + h) {
            return Err(format!("the plant state became non-finite between t = {t} and {}", t + h));
        }
        self.write(vars);
        Ok(None)
    }

    /// [position, velocity].
    fn states(&self, x: &mut [f64]) -> Result<(), String> {
        x.copy_from_slice(&[self.plant.position(), self.plant.velocity()]);
        Ok(())
    }

    fn set_states(&mut self, vars: &mut Vars, t: f64, x: &[f64]) -> Result<(), String> {
        self.plant.set_inputs(vars.current, vars.external_force);
        self.plant.set_disturbance(vars.disturbance_amplitude, vars.disturbance_frequency);
        self.plant.set_state(t, x[0], x[1]);
        self.write_continuous(vars);
        Ok(())
    }

    /// [der(position), der(velocity)] = [velocity, acceleration]: the equations the
    /// co-simulation integrates.
    fn derivatives(&mut self, vars: &Vars, dx: &mut [f64]) -> Result<(), String> {
        self.plant.set_inputs(vars.current, vars.external_force);
        self.plant.set_disturbance(vars.disturbance_amplitude, vars.disturbance_frequency);
        dx.copy_from_slice(&[self.plant.velocity(), self.plant.current_acceleration()]);
        Ok(())
    }

    /// 1 mm and 0.1 m/s: the stage's stroke and speed are of this order.
    fn nominals(&self, nominals: &mut [f64]) {
        nominals.copy_from_slice(&[1e-3, 0.1]);
    }

    /// The next sensor instant t_0 + k T_s after the current time; none where the sensor
    /// period is below the resolution of the time (no later instant is representable).
    fn next_event_time(&self) -> Option<f64> {
        let (k, _) = self.sample_index();
        let p = self.plant.params();
        let next = self.plant.start_time() + (k + 1.0) * p.sensor_period;
        (next > self.plant.time()).then_some(next)
    }

    /// At a sensor instant, the reading samples the position (with the noise of its
    /// sample, quantised) and holds it until the next instant.
    fn update_discrete(&mut self, vars: &mut Vars) -> Result<(), String> {
        if self.sample_index().1 {
            vars.position_measured = self.plant.measured_position();
        }
        Ok(())
    }
}
