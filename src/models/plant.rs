//! `WaferStagePlant`: [`crate::plant::Plant`] with the current and external force held
//! over each communication step, integrated to exactly `t + h`.
//!
//! The sensor samples on its own grid `t_k = t_0 + k T_s` (`T_s` = `sensor_period`), the
//! same in both interfaces: at time `t` the reading `position_measured` is the sample of
//! the latest instant `t_k <= t`,
//!
//! ```text
//! y(t) = quantize(p(t_k) + n_k, q),   k = floor((t - t_0) / T_s)   (instants within 1e-6 T_s read as such)
//! ```
//!
//! held until `t_{k+1}` (`variability="discrete"`). Co-Simulation: a doStep from `t` to
//! `t + h` that passes an instant not yet sampled integrates to the latest one in
//! `(t, t + h]`, samples there and goes on to `t + h`; with communication points on the
//! sensor grid (the 1 ms default) every point is an instant and the step is one
//! integration, as without the sensor. Model Exchange: the instants are time events; in
//! Event Mode at time `t` (an importer may reach an event slightly late) the latest due
//! sample is taken from the state at `t`, and the next time event is the first instant not
//! yet sampled. Which sample is next is part of the model, and so of the FMU state.
//!
//! # Partial derivatives
//!
//! `fmi2GetDirectionalDerivative`, `fmi3GetDirectionalDerivative` and
//! `fmi3GetAdjointDerivative` give exact products with the Jacobian of the equations of
//! `docs/model.md` §2 at the current time, states and inputs (analytic, from
//! [`Plant::acceleration_partials`]). With the states `x = (p, p')`, the inputs
//! `u = (i, F_ext)`, the outputs `y = (position_measured, position, velocity,
//! applied_current)` and `x' = (p', p'') = (p', f(t, p, p', i, F_ext))`:
//!
//! ```text
//! A = dx'/dx = [ 0      1     ]    B = dx'/du = [ 0      0     ]    dx'/dt = [ 0    ]
//!              [ df/dp  df/dp' ]                [ df/di  1 / M ]             [ df/dt ]
//!
//! C = dy/dx  = [ 0  0 ]            D = dy/du  = [ 0        0 ]
//!              [ 1  0 ]                         [ 0        0 ]
//!              [ 0  1 ]                         [ 0        0 ]
//!              [ 0  0 ]                         [ i_sat'   0 ]
//!
//! df/dp  = -(F_cog k cos(k p) + 2 k k_r Ke i_sat cos(2 k p + 0.7) + k_c) / M,   k = 2 pi / tau
//! df/dp' = -(Kv + (Fc / v_c)(1 - tanh^2(p' / v_c))) / M   (0 beyond |p' / v_c| = 20, where the force is +-Fc)
//! df/di  = Ke (1 - k_r sin(2 k p + 0.7)) i_sat' / M
//! df/dt  = a_d 2 pi f_d cos(2 pi f_d t)                   (FMI 3.0: time is a known)
//! i_sat' = 1 for |i| < i_max, 0 for |i| >= i_max          (at the corner: the one-sided slope towards saturation)
//! ```
//!
//! Model Exchange asks for rows of `[A B]` and `[C D]`; Co-Simulation for the columns of
//! the inputs only (`B`, `D`: the states are internal). The reading `position_measured`
//! is a discrete-time variable: between samples it is held, so its derivative with respect
//! to every continuous known is zero; the sample itself is a discrete state (the "rest" of
//! the standard's `unknowns = h(knowns, rest)`, held by a partial derivative), and the
//! quantised staircase `quantize(p + n_k, q)` it is taken from has a zero derivative
//! wherever it has one. Its row of `C` is therefore zero in every mode, though its
//! `dependencies` name `position` (a sample taken at an event does depend on it).
//! Nominal plant (friction, ripple, cogging, cable and disturbance off, |i| < i_max):
//! `A = [[0, 1], [0, -Kv/M]]`, `B = [[0, 0], [Ke/M, 1/M]]`.

use crate::fmi2::model::{Model, Wrt};
use crate::models::on_grid;
use crate::models::wafer_stage_plant::Vars;
use crate::plant::{Integrator, Plant, PlantParams};
use serde::{Deserialize, Serialize};

/// The FMU model of the stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantModel {
    plant: Plant,
    /// The index k of the first sensor sample not yet taken (an integer).
    next_sample: f64,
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

    /// The outputs and locals that follow from the state and the inputs.
    fn write_continuous(&mut self, vars: &mut Vars) {
        self.write_state(vars);
        vars.acceleration = self.plant.current_acceleration();
    }

    /// [`PlantModel::write_continuous`] but the acceleration.
    fn write_state(&self, vars: &mut Vars) {
        vars.position = self.plant.position();
        vars.velocity = self.plant.velocity();
        vars.applied_current = self.plant.applied_current();
    }

    /// [`Model::do_step`]; with [`Acceleration::Unread`] the `acceleration` output keeps its
    /// last value (the testbed, which does not read it, saves its evaluation; the state and
    /// every other output are the same). Not inlined: the benches count its instructions.
    #[inline(never)]
    pub(crate) fn advance(
        &mut self,
        vars: &mut Vars,
        t: f64,
        h: f64,
        acceleration: Acceleration,
    ) -> Result<Option<String>, String> {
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
        let end = t + h;
        let diverged = || format!("the plant state became non-finite between t = {t} and {end}");
        let (k, instant, at_end) = self.latest_instant(end);
        if k >= self.next_sample {
            // A sample is due in (t, t + h]: the latest one, where it lies.
            if !at_end {
                if !self.plant.advance_to_finite(instant) {
                    return Err(diverged());
                }
                self.sample(vars, k, instant);
            }
            if !self.plant.advance_to_finite(end) {
                return Err(diverged());
            }
            if at_end {
                self.sample(vars, k, instant);
            }
        } else if !self.plant.advance_to_finite(end) {
            return Err(diverged());
        }
        self.write_state(vars);
        if acceleration == Acceleration::Output {
            vars.acceleration = self.plant.current_acceleration();
        }
        Ok(None)
    }

    /// The latest sensor instant at or before `t`: (its index k, its time t_0 + k T_s,
    /// whether `t` is that instant within the instants' tolerance).
    fn latest_instant(&self, t: f64) -> (f64, f64, bool) {
        let (t0, ts) = (self.plant.start_time(), self.plant.params().sensor_period);
        let (at, k) = on_grid(t, t0, ts);
        let instant = t0 + k * ts;
        (k, instant, at == instant)
    }

    /// Takes sample k (at `instant`) from the current position.
    fn sample(&mut self, vars: &mut Vars, k: f64, instant: f64) {
        vars.position_measured = self.plant.reading(instant);
        self.next_sample = k + 1.0;
    }
}

/// Whether a step evaluates the `acceleration` output ([`PlantModel::advance`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Acceleration {
    /// Evaluated at the end of the step, as the FMU's output.
    Output,
    /// Not read by the caller: left as it was.
    Unread,
}

impl Model for PlantModel {
    type Vars = Vars;

    fn initialize(vars: &mut Vars, start_time: f64, _warnings: &mut Vec<String>) -> Result<Self, String> {
        let mut plant = Plant::new(Self::params(vars)?, start_time).map_err(|e| e.to_string())?;
        plant.set_inputs(vars.current, vars.external_force);
        let mut m = PlantModel { plant, next_sample: 0.0 };
        m.write_continuous(vars);
        // Sample 0 at the start time.
        m.sample(vars, 0.0, start_time);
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
        )?;
        // The next sample is one not yet taken at or before the next instant after the
        // plant's time.
        let (k, _, _) = self.latest_instant(self.plant.time());
        let n = self.next_sample;
        if !(n.fract() == 0.0 && (0.0..=k + 1.0).contains(&n)) {
            return Err(format!(
                "plant: its next sensor sample is number {n}; expected a whole number from 0 to {} (the sample after the plant's time {})",
                k + 1.0,
                self.plant.time()
            ));
        }
        Ok(())
    }

    fn do_step(&mut self, vars: &mut Vars, t: f64, h: f64) -> Result<Option<String>, String> {
        self.advance(vars, t, h, Acceleration::Output)
    }

    /// `applied_current` follows the current at once (the other outputs are of the state).
    fn inputs_set(&mut self, vars: &mut Vars) {
        let limit = self.plant.params().current_limit;
        vars.applied_current = vars.current.clamp(-limit, limit);
    }

    /// [position, velocity].
    fn states(&self, x: &mut [f64]) -> Result<(), String> {
        x.copy_from_slice(&[self.plant.position(), self.plant.velocity()]);
        Ok(())
    }

    /// The state and the outputs at `t`; the acceleration by [`Plant::near_acceleration`]
    /// (within 1e-18 m/s^2 of the co-simulation's output).
    fn set_states(&mut self, vars: &mut Vars, t: f64, x: &[f64]) -> Result<(), String> {
        self.plant.set_inputs(vars.current, vars.external_force);
        self.plant.set_disturbance(vars.disturbance_amplitude, vars.disturbance_frequency);
        self.plant.set_state(t, x[0], x[1]);
        self.write_state(vars);
        vars.acceleration = self.plant.near_acceleration();
        Ok(())
    }

    /// [der(position), der(velocity)] = [velocity, acceleration]: the equations the
    /// co-simulation integrates, as [`Model::set_states`] wrote them into `vars` (the
    /// framework calls this after it, at the same time, states and inputs).
    fn derivatives(&mut self, vars: &Vars, dx: &mut [f64]) -> Result<(), String> {
        dx.copy_from_slice(&[vars.velocity, vars.acceleration]);
        Ok(())
    }

    /// The first sensor instant not yet sampled, t_0 + k T_s; none where the sensor period
    /// is below the resolution of the time (no later instant is representable).
    fn next_event_time(&self) -> Option<f64> {
        let p = self.plant.params();
        let next = self.plant.start_time() + self.next_sample * p.sensor_period;
        (next > self.plant.time()).then_some(next)
    }

    /// The entries of A, B, C, D (and the time column) of the module doc.
    fn partial_derivative(&mut self, vars: &Vars, unknown: u32, known: Wrt) -> Result<f64, String> {
        use crate::models::wafer_stage_plant::vr;
        self.plant.set_inputs(vars.current, vars.external_force);
        self.plant.set_disturbance(vars.disturbance_amplitude, vars.disturbance_frequency);
        let one_if = |r: u32| if known == Wrt::Real(r) { 1.0 } else { 0.0 };
        Ok(match unknown {
            vr::POSITION_MEASURED => 0.0,
            vr::POSITION => one_if(vr::POSITION),
            vr::VELOCITY => one_if(vr::VELOCITY),
            vr::APPLIED_CURRENT => one_if(vr::CURRENT) * self.plant.applied_current_slope(),
            vr::ACCELERATION => {
                let d = self.plant.acceleration_partials();
                match known {
                    Wrt::Time => d.time,
                    Wrt::Real(vr::POSITION) => d.position,
                    Wrt::Real(vr::VELOCITY) => d.velocity,
                    Wrt::Real(vr::CURRENT) => d.current,
                    Wrt::Real(vr::EXTERNAL_FORCE) => d.external_force,
                    Wrt::Real(_) => 0.0,
                }
            }
            other => return Err(format!("value reference {other} is not an unknown of the plant")),
        })
    }

    /// Takes the latest sample that is due at the current time, if not yet taken (an
    /// importer may reach the instant late: the sample is from the state it brings).
    fn update_discrete(&mut self, vars: &mut Vars) -> Result<(), String> {
        let (k, instant, _) = self.latest_instant(self.plant.time());
        if k >= self.next_sample {
            self.sample(vars, k, instant);
        }
        Ok(())
    }
}
