//! Scan reference (`docs/model.md` §3): a back-and-forth scan 0 -> L -> 0, repeated, with a
//! third-order (jerk-limited) profile, evaluated in closed form at any time.
//!
//! One move of stroke L at scan velocity V with limits A (acceleration) and J (jerk):
//!
//! ```text
//! T_j = A / J,  T_a = V / A - T_j          if V J >= A^2 (the acceleration limit is reached)
//! T_j = sqrt(V / J),  T_a = 0              otherwise
//! T_acc = 2 T_j + T_a,  d_acc = V T_acc / 2,  T_v = (L - 2 d_acc) / V  (must be >= 0)
//! jerk: +J (T_j), 0 (T_a), -J (T_j), 0 (T_v), -J (T_j), 0 (T_a), +J (T_j)
//! ```
//!
//! The first half of a move is evaluated from polynomial segments
//! `p = p_i + v_i dt + a_i dt^2/2 + j_i dt^3/6`; the second half by the symmetry
//! `p(T_m - t) = L - p(t)`, so a move ends exactly at L (and the return exactly at 0).
//! The schedule is `cycles x (dwell, up, dwell, down)` then a final dwell; before 0 and
//! after the end the reference rests at 0. With the defaults: T_j = 10 ms, T_a = 54 ms,
//! d_acc = 1.184 mm, T_v = 1.176 s, T_m = 1.324 s, 6.796 s in all.

use crate::control::{require_positive, ParamError};
#[cfg(not(feature = "std"))]
use crate::math::Float;
use alloc::format;
use serde::{Deserialize, Serialize};

/// Trajectory parameters (`docs/model.md` §3.2 defaults).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryParams {
    /// Stroke L [m].
    pub scan_length: f64,
    /// Constant scan velocity V [m/s].
    pub scan_velocity: f64,
    /// Acceleration limit A [m/s^2].
    pub max_acceleration: f64,
    /// Jerk limit J [m/s^3].
    pub max_jerk: f64,
    /// Standstill before each move and at the end [s].
    pub dwell_time: f64,
    /// Number of back-and-forth cycles.
    pub cycles: u32,
}

impl Default for TrajectoryParams {
    fn default() -> Self {
        TrajectoryParams {
            scan_length: 0.04,
            scan_velocity: 0.032,
            max_acceleration: 0.5,
            max_jerk: 50.0,
            dwell_time: 0.3,
            cycles: 2,
        }
    }
}

/// Reference position, velocity, acceleration and jerk at one instant.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Reference {
    pub position: f64,
    pub velocity: f64,
    pub acceleration: f64,
    pub jerk: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Segment {
    t0: f64,
    p0: f64,
    v0: f64,
    a0: f64,
    jerk: f64,
}

/// The designed scan profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    params: TrajectoryParams,
    jerk_time: f64,
    accel_time: f64,
    cruise_time: f64,
    move_time: f64,
    /// Segments of the first half of a move: +J, 0, -J, cruise (until T_m / 2).
    half: [Segment; 4],
}

impl Trajectory {
    /// Validates the parameters and designs the profile. Fails when a limit is not
    /// positive or the velocity cannot be reached within the stroke.
    pub fn new(params: TrajectoryParams) -> Result<Self, ParamError> {
        require_positive("scan_length", params.scan_length)?;
        require_positive("scan_velocity", params.scan_velocity)?;
        require_positive("max_acceleration", params.max_acceleration)?;
        require_positive("max_jerk", params.max_jerk)?;
        if !(params.dwell_time.is_finite() && params.dwell_time >= 0.0) {
            return Err(ParamError {
                name: "dwell_time",
                value: params.dwell_time,
                expected: ">= 0 and finite".into(),
            });
        }
        if params.cycles == 0 {
            return Err(ParamError { name: "cycles", value: 0.0, expected: ">= 1".into() });
        }
        let (v, a, j, l) =
            (params.scan_velocity, params.max_acceleration, params.max_jerk, params.scan_length);
        let (tj, ta) = if v * j >= a * a { (a / j, v / a - a / j) } else { ((v / j).sqrt(), 0.0) };
        let t_acc = 2.0 * tj + ta;
        let d_acc = v * t_acc / 2.0;
        let tv = (l - 2.0 * d_acc) / v;
        if tv < 0.0 {
            return Err(ParamError {
                name: "scan_velocity",
                value: v,
                expected: format!(
                    "a velocity reachable within scan_length = {l} m: accelerating to it and back takes {:.6} m with max_acceleration = {a} and max_jerk = {j}",
                    2.0 * d_acc
                ),
            });
        }
        let a_peak = j * tj;
        let mut half = [Segment { t0: 0.0, p0: 0.0, v0: 0.0, a0: 0.0, jerk: j }; 4];
        let durations = [tj, ta, tj];
        let jerks = [0.0, -j, 0.0];
        for i in 0..3 {
            let s = half[i];
            let dt = durations[i];
            half[i + 1] = Segment {
                t0: s.t0 + dt,
                p0: s.p0 + s.v0 * dt + s.a0 * dt * dt / 2.0 + s.jerk * dt * dt * dt / 6.0,
                v0: s.v0 + s.a0 * dt + s.jerk * dt * dt / 2.0,
                a0: s.a0 + s.jerk * dt,
                jerk: jerks[i],
            };
        }
        // Exact values at the known joints (removes rounding in the propagation).
        half[1].a0 = a_peak;
        half[3].a0 = 0.0;
        half[3].v0 = v;
        Ok(Trajectory {
            params,
            jerk_time: tj,
            accel_time: ta,
            cruise_time: tv,
            move_time: 2.0 * t_acc + tv,
            half,
        })
    }

    /// The parameters of this profile.
    pub fn params(&self) -> &TrajectoryParams {
        &self.params
    }

    /// Duration of one move 0 -> L [s].
    pub fn move_time(&self) -> f64 {
        self.move_time
    }

    /// Jerk phase T_j [s].
    pub fn jerk_time(&self) -> f64 {
        self.jerk_time
    }

    /// Constant-acceleration phase T_a [s].
    pub fn accel_time(&self) -> f64 {
        self.accel_time
    }

    /// Constant-velocity phase T_v [s].
    pub fn cruise_time(&self) -> f64 {
        self.cruise_time
    }

    /// Total duration: cycles (2 dwell + 2 move) + dwell [s].
    pub fn duration(&self) -> f64 {
        f64::from(self.params.cycles) * self.cycle_time() + self.params.dwell_time
    }

    fn cycle_time(&self) -> f64 {
        2.0 * (self.params.dwell_time + self.move_time)
    }

    /// Start times of the up and down moves, in order: (start, direction +1 or -1).
    pub fn moves(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        let d = self.params.dwell_time;
        (0..self.params.cycles).flat_map(move |c| {
            let t0 = f64::from(c) * self.cycle_time();
            [(t0 + d, 1.0), (t0 + 2.0 * d + self.move_time, -1.0)]
        })
    }

    /// The profile of one move 0 -> L at time `t` since its start (0 <= t <= T_m).
    fn in_move(&self, t: f64) -> Reference {
        let tm = self.move_time;
        let (mirror, tau) = if t > tm / 2.0 { (true, tm - t) } else { (false, t) };
        let s = self.half.iter().rev().find(|s| tau >= s.t0).unwrap_or(&self.half[0]);
        let dt = tau - s.t0;
        let p = s.p0 + s.v0 * dt + s.a0 * dt * dt / 2.0 + s.jerk * dt * dt * dt / 6.0;
        let v = s.v0 + s.a0 * dt + s.jerk * dt * dt / 2.0;
        let a = s.a0 + s.jerk * dt;
        if mirror {
            Reference { position: self.params.scan_length - p, velocity: v, acceleration: -a, jerk: s.jerk }
        } else {
            Reference { position: p, velocity: v, acceleration: a, jerk: s.jerk }
        }
    }

    /// The reference at time `t` [s] since the start of the scan.
    pub fn eval(&self, t: f64) -> Reference {
        let d = self.params.dwell_time;
        let rest = Reference::default();
        if !(t >= 0.0) || t >= f64::from(self.params.cycles) * self.cycle_time() {
            return rest;
        }
        let c = (t / self.cycle_time()).floor();
        let tau = t - c * self.cycle_time();
        let tm = self.move_time;
        if tau < d {
            rest
        } else if tau < d + tm {
            self.in_move(tau - d)
        } else if tau < 2.0 * d + tm {
            Reference { position: self.params.scan_length, ..rest }
        } else if tau < 2.0 * (d + tm) {
            let r = self.in_move(tau - 2.0 * d - tm);
            Reference {
                position: self.params.scan_length - r.position,
                velocity: -r.velocity,
                acceleration: -r.acceleration,
                jerk: -r.jerk,
            }
        } else {
            rest
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn traj() -> Trajectory {
        Trajectory::new(TrajectoryParams::default()).unwrap()
    }

    #[test]
    fn default_timing_matches_the_spec() {
        let t = traj();
        assert!((t.jerk_time() - 0.010).abs() < 1e-15);
        assert!((t.accel_time() - 0.054).abs() < 1e-15);
        assert!((t.cruise_time() - 1.176).abs() < 1e-12);
        assert!((t.move_time() - 1.324).abs() < 1e-12);
        assert!((t.duration() - 6.796).abs() < 1e-12, "{}", t.duration());
        let d_acc = t.half[3].p0;
        assert!((d_acc - 0.001184).abs() < 1e-15, "{d_acc}");
    }

    #[test]
    fn reaches_exactly_l_and_returns_exactly_to_zero() {
        let t = traj();
        let moves: Vec<_> = t.moves().collect();
        assert_eq!(moves.len(), 4);
        let (up, _) = moves[0];
        let end_up = t.eval(up + t.move_time());
        assert_eq!(end_up.position, 0.04);
        assert_eq!(end_up.velocity, 0.0);
        let (down, dir) = moves[1];
        assert_eq!(dir, -1.0);
        assert_eq!(t.eval(down + t.move_time()).position, 0.0);
        assert_eq!(t.eval(t.duration() + 1.0), Reference::default());
        assert_eq!(t.eval(-1.0), Reference::default());
    }

    #[test]
    fn peak_velocity_is_the_scan_velocity() {
        let t = traj();
        let mut vmax: f64 = 0.0;
        let mut amax: f64 = 0.0;
        let n = 100_000;
        for k in 0..=n {
            let r = t.eval(t.duration() * f64::from(k) / f64::from(n));
            vmax = vmax.max(r.velocity.abs());
            amax = amax.max(r.acceleration.abs());
        }
        assert!((vmax - 0.032).abs() < 1e-15, "{vmax}");
        assert!(amax <= 0.5 + 1e-12 && amax > 0.5 - 1e-9, "{amax}");
    }

    #[test]
    fn continuous_at_every_joint() {
        let t = traj();
        let d = t.params().dwell_time;
        let mut joints = vec![];
        for (start, _) in t.moves() {
            let mut s = start;
            for dt in [
                0.0,
                t.jerk_time(),
                t.accel_time(),
                t.jerk_time(),
                t.cruise_time(),
                t.jerk_time(),
                t.accel_time(),
                t.jerk_time(),
            ] {
                s += dt;
                joints.push(s);
            }
        }
        joints.push(t.duration() - d);
        let eps = 1e-9;
        for &tj in &joints {
            let a = t.eval(tj - eps);
            let b = t.eval(tj + eps);
            // Jumps over 2 eps are bounded by the next derivative times 2 eps.
            assert!((a.position - b.position).abs() < 0.04 * 2.0 * eps, "r at {tj}");
            assert!((a.velocity - b.velocity).abs() < 0.5 * 2.0 * eps * 1.01, "r' at {tj}");
            assert!((a.acceleration - b.acceleration).abs() < 50.0 * 2.0 * eps * 1.01, "r'' at {tj}");
        }
        // The position integrates the velocity (trapezoid over the whole scan).
        let n = 200_000;
        let h = t.duration() / f64::from(n);
        let mut p = 0.0;
        let mut worst: f64 = 0.0;
        for k in 0..n {
            let (r0, r1) = (t.eval(f64::from(k) * h), t.eval(f64::from(k + 1) * h));
            p += 0.5 * h * (r0.velocity + r1.velocity);
            worst = worst.max((p - r1.position).abs());
        }
        assert!(worst < 1e-9, "position vs integrated velocity: {worst}");
    }

    #[test]
    fn rejects_impossible_parameters() {
        let p = TrajectoryParams { scan_length: 0.001, ..Default::default() };
        let e = Trajectory::new(p).unwrap_err();
        assert_eq!(e.name, "scan_velocity");
        assert!(e.expected.contains("reachable"));
        for (name, p) in [
            ("max_jerk", TrajectoryParams { max_jerk: 0.0, ..Default::default() }),
            ("max_acceleration", TrajectoryParams { max_acceleration: -1.0, ..Default::default() }),
            ("scan_velocity", TrajectoryParams { scan_velocity: f64::NAN, ..Default::default() }),
            ("dwell_time", TrajectoryParams { dwell_time: -0.1, ..Default::default() }),
            ("cycles", TrajectoryParams { cycles: 0, ..Default::default() }),
        ] {
            assert_eq!(Trajectory::new(p).unwrap_err().name, name);
        }
        // Velocity limited by the jerk: no constant-acceleration phase.
        let t = Trajectory::new(TrajectoryParams { max_acceleration: 10.0, ..Default::default() }).unwrap();
        assert_eq!(t.accel_time(), 0.0);
        assert!((t.jerk_time() - (0.032f64 / 50.0).sqrt()).abs() < 1e-15);
    }
}
