//! The PMLSM wafer stage (`docs/model.md` §2, paper eqs. 1-4 with the unmodelled effects).
//!
//! ```text
//! M p'' = Ke i_sat - Kv p' - Fc tanh(p'/v_c) - F_ripple(p, i_sat) - F_cable(p) + M d_ext(t) + F_ext
//! i_sat    = clamp(i, -i_max, +i_max)
//! F_ripple = F_cog sin(2 pi p / tau) + k_r Ke i_sat sin(4 pi p / tau + 0.7)
//! F_cable  = F_0 + k_c p
//! d_ext(t) = a_d sin(2 pi f_d t)
//! y        = quantize(p + n_k, q),  n_k ~ N(0, sigma^2),  k = floor(t / T_s)
//! ```
//!
//! [`Plant::advance`] integrates with fixed RK4 substeps `h_s` from `t` to `t + h`,
//! shortening the last substep so that it ends exactly at `t + h`; the input is held over
//! the step. The noise of sensor sample `k` is a function of `(seed, k)` only (a ChaCha8
//! stream per sample), so readings do not depend on the communication step.

use crate::control::{require_non_negative, require_positive, ParamError};
use crate::models::INSTANT_TOLERANCE;
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Plant parameters (`docs/model.md` §2.2 defaults: the nominal model is wrong by
/// delta_A = +0.3, delta_B = -0.15).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlantParams {
    /// Moving mass M [kg].
    pub mass: f64,
    /// Force constant Ke [N/A].
    pub force_constant: f64,
    /// Viscous friction Kv [N s/m].
    pub viscous_friction: f64,
    /// Coulomb friction Fc [N].
    pub coulomb_friction: f64,
    /// Velocity scale v_c of the smoothed Coulomb friction [m/s].
    pub coulomb_velocity: f64,
    /// Cogging amplitude F_cog [N].
    pub cogging_force: f64,
    /// Relative ripple k_r [-].
    pub ripple_factor: f64,
    /// Magnet pitch tau [m].
    pub magnet_pitch: f64,
    /// Cable force offset F_0 [N].
    pub cable_force: f64,
    /// Cable stiffness k_c [N/m].
    pub cable_stiffness: f64,
    /// Disturbance amplitude a_d [m/s^2].
    pub disturbance_amplitude: f64,
    /// Disturbance frequency f_d [Hz].
    pub disturbance_frequency: f64,
    /// Amplifier saturation i_max [A].
    pub current_limit: f64,
    /// Quantisation step q [m] (0: none).
    pub sensor_resolution: f64,
    /// Noise standard deviation sigma [m] (0: none).
    pub sensor_noise: f64,
    /// Noise seed.
    pub noise_seed: u64,
    /// Sensor sample period T_s [s].
    pub sensor_period: f64,
    /// RK4 substep h_s [s].
    pub integrator_step: f64,
    /// p(0) [m].
    pub initial_position: f64,
    /// p'(0) [m/s].
    pub initial_velocity: f64,
}

impl Default for PlantParams {
    fn default() -> Self {
        PlantParams {
            mass: 10.0,
            force_constant: 33.2554,
            viscous_friction: 14.196,
            coulomb_friction: 0.2,
            coulomb_velocity: 1e-4,
            cogging_force: 0.5,
            ripple_factor: 0.02,
            magnet_pitch: 0.024,
            cable_force: 1.0,
            cable_stiffness: 50.0,
            disturbance_amplitude: 0.0,
            disturbance_frequency: 1.0,
            current_limit: 3.0,
            sensor_resolution: 1e-9,
            sensor_noise: 1e-9,
            noise_seed: 1,
            sensor_period: 1e-3,
            integrator_step: 1e-4,
            initial_position: 0.0,
            initial_velocity: 0.0,
        }
    }
}

impl PlantParams {
    /// The purely linear plant `M p'' = Ke i - Kv p'`: friction, ripple, cable, disturbance,
    /// noise and quantisation off, saturation far away.
    pub fn linear() -> Self {
        PlantParams {
            coulomb_friction: 0.0,
            cogging_force: 0.0,
            ripple_factor: 0.0,
            cable_force: 0.0,
            cable_stiffness: 0.0,
            sensor_resolution: 0.0,
            sensor_noise: 0.0,
            current_limit: 1e9,
            ..Default::default()
        }
    }

    /// Checks every parameter; the error names it and the valid range.
    pub fn validate(&self) -> Result<(), ParamError> {
        require_positive("mass", self.mass)?;
        require_positive("force_constant", self.force_constant)?;
        for (name, v) in [
            ("viscous_friction", self.viscous_friction),
            ("cable_force", self.cable_force),
            ("cable_stiffness", self.cable_stiffness),
            ("disturbance_amplitude", self.disturbance_amplitude),
            ("initial_position", self.initial_position),
            ("initial_velocity", self.initial_velocity),
        ] {
            if !v.is_finite() {
                return Err(ParamError { name, value: v, expected: "finite".into() });
            }
        }
        require_non_negative("coulomb_friction", self.coulomb_friction)?;
        require_positive("coulomb_velocity", self.coulomb_velocity)?;
        require_non_negative("cogging_force", self.cogging_force)?;
        require_non_negative("ripple_factor", self.ripple_factor)?;
        require_positive("magnet_pitch", self.magnet_pitch)?;
        require_non_negative("disturbance_frequency", self.disturbance_frequency)?;
        require_positive("current_limit", self.current_limit)?;
        require_non_negative("sensor_resolution", self.sensor_resolution)?;
        require_non_negative("sensor_noise", self.sensor_noise)?;
        require_positive("sensor_period", self.sensor_period)?;
        require_positive("integrator_step", self.integrator_step)
    }
}

/// The plant state and its integrator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plant {
    params: PlantParams,
    /// [p, p'].
    x: Vector2<f64>,
    time: f64,
    /// t_0: the substep grid is `t_0 + j h_s`.
    start_time: f64,
    current: f64,
    external_force: f64,
}

impl Plant {
    /// A plant at rest at `initial_position` at time `start_time`.
    pub fn new(params: PlantParams, start_time: f64) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(Plant {
            params,
            x: Vector2::new(params.initial_position, params.initial_velocity),
            time: start_time,
            start_time,
            current: 0.0,
            external_force: 0.0,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// Changes the tunable disturbance (a_d [m/s^2], f_d [Hz]).
    pub fn set_disturbance(&mut self, amplitude: f64, frequency: f64) {
        self.params.disturbance_amplitude = amplitude;
        self.params.disturbance_frequency = frequency;
    }

    /// Sets the inputs held during the next [`Plant::advance`].
    pub fn set_inputs(&mut self, current: f64, external_force: f64) {
        self.current = current;
        self.external_force = external_force;
    }

    /// True position p [m].
    pub fn position(&self) -> f64 {
        self.x[0]
    }

    /// True velocity p' [m/s].
    pub fn velocity(&self) -> f64 {
        self.x[1]
    }

    /// Time of the state [s].
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The current after saturation [A].
    pub fn applied_current(&self) -> f64 {
        self.current.clamp(-self.params.current_limit, self.params.current_limit)
    }

    /// Acceleration p'' at time `t` and state `x` with the held inputs.
    pub fn acceleration(&self, t: f64, x: &Vector2<f64>) -> f64 {
        let p = &self.params;
        let i = self.applied_current();
        let (pos, vel) = (x[0], x[1]);
        let k = 2.0 * PI / p.magnet_pitch;
        let ripple = p.cogging_force * (k * pos).sin()
            + p.ripple_factor * p.force_constant * i * (2.0 * k * pos + 0.7).sin();
        let cable = p.cable_force + p.cable_stiffness * pos;
        let friction = p.viscous_friction * vel + p.coulomb_friction * (vel / p.coulomb_velocity).tanh();
        let disturbance = p.disturbance_amplitude * (2.0 * PI * p.disturbance_frequency * t).sin();
        (p.force_constant * i - friction - ripple - cable + self.external_force) / p.mass + disturbance
    }

    fn derivative(&self, t: f64, x: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(x[1], self.acceleration(t, x))
    }

    /// Grid point `j` of the substep grid, `t_0 + j h_s`.
    fn grid_point(&self, j: f64) -> f64 {
        self.start_time + j * self.params.integrator_step
    }

    /// `t` on the substep grid: the grid point within [`INSTANT_TOLERANCE`] substeps of it,
    /// or `t` itself; with the index of the last grid point at or before it.
    fn on_grid(&self, t: f64) -> (f64, f64) {
        let u = (t - self.start_time) / self.params.integrator_step;
        let j = u.round();
        if (u - j).abs() <= INSTANT_TOLERANCE {
            (self.grid_point(j), j)
        } else {
            (t, u.floor())
        }
    }

    /// Integrates from the current time to `t_end` with RK4 substeps on the grid
    /// `t_0 + j h_s` (j counted as an integer): full substeps between grid points, a
    /// shortened one from or to a point off the grid. A `t_end` within
    /// [`INSTANT_TOLERANCE`] substeps of a grid point is that grid point, so the state at a
    /// grid point depends only on the grid points covered, not on how a master rounds or
    /// cuts time. Allocates nothing.
    pub fn advance_to(&mut self, t_end: f64) {
        let hs = self.params.integrator_step;
        let (t_end, _) = self.on_grid(t_end);
        let (mut t, mut j) = self.on_grid(self.time);
        while t < t_end {
            let next = self.grid_point(j + 1.0);
            // A substep below the resolution of t (next == t at a large time) would never
            // advance: take the rest of the step as one substep.
            let (h, to) = if next <= t || next > t_end {
                (t_end - t, t_end)
            } else if t == self.grid_point(j) {
                (hs, next)
            } else {
                (next - t, next)
            };
            let x = self.x;
            let k1 = self.derivative(t, &x);
            let k2 = self.derivative(t + h / 2.0, &(x + k1 * (h / 2.0)));
            let k3 = self.derivative(t + h / 2.0, &(x + k2 * (h / 2.0)));
            let k4 = self.derivative(t + h, &(x + k3 * h));
            self.x = x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            t = to;
            j += 1.0;
        }
        self.time = t_end.max(self.time);
    }

    /// Index of the sensor sample that a reading at time `t` belongs to.
    pub fn sensor_index(&self, t: f64) -> u64 {
        let k = (t / self.params.sensor_period + INSTANT_TOLERANCE).floor();
        if k <= 0.0 {
            0
        } else {
            k as u64
        }
    }

    /// Gaussian noise of sensor sample `k`: a function of (noise_seed, k) only.
    pub fn noise(&self, k: u64) -> f64 {
        if self.params.sensor_noise == 0.0 {
            return 0.0;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(self.params.noise_seed);
        rng.set_stream(k);
        let n: f64 = rng.sample(StandardNormal);
        self.params.sensor_noise * n
    }

    /// Sensor reading y = quantize(p + n_k, q) at the current time.
    pub fn measured_position(&self) -> f64 {
        let y = self.x[0] + self.noise(self.sensor_index(self.time));
        let q = self.params.sensor_resolution;
        if q > 0.0 {
            // `+ 0.0` turns a rounded -0.0 into 0.0.
            (y / q).round() * q + 0.0
        } else {
            y
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Closed-form response of M p'' = Ke i - Kv p' to a constant current from rest:
    /// v(t) = (Ke i / Kv)(1 - e^{-a t}), p(t) = (Ke i / Kv)(t - (1 - e^{-a t}) / a), a = Kv/M.
    fn linear_solution(p: &PlantParams, i: f64, t: f64) -> (f64, f64) {
        let a = p.viscous_friction / p.mass;
        let vinf = p.force_constant * i / p.viscous_friction;
        (vinf * (t - (-(a * t)).exp_m1() * -1.0 / a), vinf * -(-(a * t)).exp_m1())
    }

    #[test]
    fn linear_part_matches_the_closed_form() {
        let params = PlantParams::linear();
        let mut plant = Plant::new(params, 0.0).unwrap();
        plant.set_inputs(0.7, 0.0);
        let mut worst: f64 = 0.0;
        for k in 1..=2000 {
            let t = f64::from(k) * 1e-3;
            plant.advance_to(t);
            let (p, v) = linear_solution(&params, 0.7, t);
            worst = worst.max((plant.position() - p).abs() / p.abs().max(1e-12));
            assert!((plant.velocity() - v).abs() <= 1e-12 * v.abs().max(1.0));
            assert_eq!(plant.measured_position(), plant.position());
        }
        assert!(worst < 1e-10, "relative position error {worst}");
    }

    #[test]
    fn variable_steps_reach_the_point_exactly_and_agree() {
        let mut a = Plant::new(PlantParams::default(), 0.0).unwrap();
        let mut b = a.clone();
        a.set_inputs(1.0, 0.0);
        b.set_inputs(1.0, 0.0);
        a.advance_to(0.01);
        for t in [0.00025, 0.0033, 0.007, 0.01] {
            b.advance_to(t);
            assert_eq!(b.time(), t);
        }
        assert!((a.position() - b.position()).abs() < 1e-12);
    }

    #[test]
    fn noise_depends_on_seed_and_index_only() {
        let plant = Plant::new(PlantParams::default(), 0.0).unwrap();
        assert_eq!(plant.noise(5), plant.noise(5));
        assert_ne!(plant.noise(5), plant.noise(6));
        let n: Vec<f64> = (0..20_000).map(|k| plant.noise(k) / 1e-9).collect();
        let mean = n.iter().sum::<f64>() / n.len() as f64;
        let var = n.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n.len() as f64;
        assert!(mean.abs() < 0.03 && (var - 1.0).abs() < 0.05, "mean {mean} var {var}");
        assert_eq!(plant.sensor_index(0.003), 3);
        assert_eq!(plant.sensor_index(0.0029999), 2);
    }

    #[test]
    fn saturation_ripple_and_disturbance() {
        let mut plant = Plant::new(PlantParams::default(), 0.0).unwrap();
        plant.set_inputs(10.0, 0.0);
        assert_eq!(plant.applied_current(), 3.0);
        let x = Vector2::new(0.0, 0.0);
        let p = PlantParams::default();
        let expected = (p.force_constant * 3.0
            - p.ripple_factor * p.force_constant * 3.0 * 0.7f64.sin()
            - p.cable_force)
            / p.mass;
        assert!((plant.acceleration(0.0, &x) - expected).abs() < 1e-12);
        plant.set_disturbance(0.03, 1.0);
        assert!((plant.acceleration(0.25, &x) - expected - 0.03).abs() < 1e-12);
        assert_eq!(Plant::new(PlantParams { mass: 0.0, ..p }, 0.0).unwrap_err().name, "mass");
    }
}
