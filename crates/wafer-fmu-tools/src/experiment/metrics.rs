//! Tracking metrics of one scan (`docs/model.md` §7), computed from a recorded trace.
//!
//! With e_n the tracking error as the sensor reads it, y_n - r_n (measured position minus
//! reference), at the communication points t_n = n h:
//!
//! * RMS `sqrt(mean e_n^2)` and peak `max |e_n|` over the whole scan, and the same of the
//!   stage's true error e*_n = x_n - r_n (true position minus reference);
//! * MA and MSD over the exposure window (slit width / scan velocity, e.g. 8 mm / 32 mm/s
//!   = 0.25 s = 250 samples) sliding through each constant-velocity phase: `MA = max |mean|`
//!   and `MSD = max std` over all windows that lie entirely inside a constant-velocity
//!   phase (population standard deviation);
//! * settling time after each acceleration phase: the time from the end of the phase until
//!   |e| stays within the band (default 1 um) for the rest of the following phase; the
//!   largest over all phases (infinite when some phase never settles);
//! * RMS and peak current; chattering index `sum |u_n - u_{n-1}|` [A]; saturation duty,
//!   the fraction of samples with |u_n| at the current limit.

use crate::master::Trace;
use wafer_core::trajectory::Trajectory;

/// Window and band settings of the metrics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricSettings {
    /// Slit width of the exposure window [m] (default 8 mm).
    pub slit_width: f64,
    /// Settling band [m] (default 1 um).
    pub settling_band: f64,
    /// Current limit of the controller output [A].
    pub current_limit: f64,
}

impl Default for MetricSettings {
    fn default() -> Self {
        MetricSettings { slit_width: 8e-3, settling_band: 1e-6, current_limit: 3.0 }
    }
}

impl MetricSettings {
    /// The defaults with the current limit of the controller's start values (its
    /// `current_limit`, 3 A when not set).
    pub fn for_controller(
        controller: &std::collections::BTreeMap<String, crate::description::Start>,
    ) -> Self {
        use crate::description::Start;
        let current_limit = match controller.get("current_limit") {
            Some(Start::Real(x)) => *x,
            Some(Start::Integer(i)) => f64::from(*i),
            _ => MetricSettings::default().current_limit,
        };
        MetricSettings { current_limit, ..MetricSettings::default() }
    }
}

/// Metrics of one scan.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Metrics {
    /// RMS of the error as measured, y - r [m] (Table 1's).
    pub rms_error: f64,
    /// Largest |y - r| [m].
    pub peak_error: f64,
    /// RMS of the stage's true error, x - r [m].
    pub rms_true_error: f64,
    /// Largest |x - r| [m].
    pub peak_true_error: f64,
    /// Time of the peak error [s].
    pub peak_time: f64,
    /// Whether the peak lies where the velocity changes: in an acceleration or
    /// deceleration phase or within 50 ms after one.
    pub peak_in_transition: bool,
    pub ma: f64,
    pub msd: f64,
    /// Largest settling time after an acceleration phase [s].
    pub settling_time: f64,
    pub rms_current: f64,
    pub peak_current: f64,
    /// sum |u_n - u_{n-1}| [A].
    pub chattering: f64,
    /// Fraction of samples at the current limit.
    pub saturation_duty: f64,
}

/// Phases of a move in time since the scan start: (start, end) of the constant-velocity
/// phases, and of the phases that follow an acceleration (the cruise after the
/// acceleration, the dwell after the deceleration).
fn phases(traj: &Trajectory) -> (Vec<(f64, f64)>, Vec<(f64, f64)>) {
    let t_acc = 2.0 * traj.jerk_time() + traj.accel_time();
    let tv = traj.cruise_time();
    let dwell = traj.params().dwell_time;
    let mut cruise = vec![];
    let mut after_acc = vec![];
    for (start, _) in traj.moves() {
        let c0 = start + t_acc;
        let c1 = c0 + tv;
        cruise.push((c0, c1));
        after_acc.push((c0, c1));
        let stop = c1 + t_acc;
        after_acc.push((stop, stop + dwell));
    }
    (cruise, after_acc)
}

fn index_range(trace: &Trace, from: f64, to: f64) -> std::ops::Range<usize> {
    let lo = trace.time.partition_point(|&t| t < from - 1e-12);
    let hi = trace.time.partition_point(|&t| t <= to + 1e-12);
    lo..hi.max(lo)
}

/// Computes the metrics of `trace`, a scan of `traj`.
pub fn compute(trace: &Trace, traj: &Trajectory, s: &MetricSettings) -> Metrics {
    let e = &trace.error;
    let u = &trace.current;
    let n = e.len().max(1) as f64;
    let mut m = Metrics {
        rms_error: (e.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
        peak_error: e.iter().fold(0.0, |a, x| a.max(x.abs())),
        rms_true_error: (trace.true_error.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
        peak_true_error: trace.true_error.iter().fold(0.0, |a, x| a.max(x.abs())),
        rms_current: (u.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
        peak_current: u.iter().fold(0.0, |a, x| a.max(x.abs())),
        chattering: u.windows(2).map(|w| (w[1] - w[0]).abs()).sum(),
        saturation_duty: u.iter().filter(|x| x.abs() >= s.current_limit * (1.0 - 1e-12)).count() as f64 / n,
        ..Metrics::default()
    };
    if let Some((i, _)) = e.iter().enumerate().max_by(|a, b| a.1.abs().total_cmp(&b.1.abs())) {
        m.peak_time = trace.time[i];
        let t_acc = 2.0 * traj.jerk_time() + traj.accel_time();
        m.peak_in_transition = traj.moves().any(|(start, _)| {
            let decel = start + t_acc + traj.cruise_time();
            [start, decel].iter().any(|&p| m.peak_time >= p && m.peak_time <= p + t_acc + 0.05)
        });
    }
    let h = if trace.time.len() > 1 { trace.time[1] - trace.time[0] } else { 1e-3 };
    let window = ((s.slit_width / traj.params().scan_velocity) / h).round().max(1.0) as usize;
    let (cruise, after_acc) = phases(traj);
    for (c0, c1) in cruise {
        let r = index_range(trace, c0, c1);
        let seg = &e[r];
        if seg.len() < window {
            continue;
        }
        // Running sums: O(1) per window position.
        let (mut sum, mut sq) = (0.0, 0.0);
        for (i, &x) in seg.iter().enumerate() {
            sum += x;
            sq += x * x;
            if i >= window {
                let old = seg[i - window];
                sum -= old;
                sq -= old * old;
            }
            if i + 1 >= window {
                let w = window as f64;
                let mean = sum / w;
                let var = (sq / w - mean * mean).max(0.0);
                m.ma = m.ma.max(mean.abs());
                m.msd = m.msd.max(var.sqrt());
            }
        }
    }
    for (p0, p1) in after_acc {
        let r = index_range(trace, p0, p1);
        let seg = &e[r.clone()];
        let last_out = seg.iter().rposition(|x| x.abs() > s.settling_band);
        let settle = match last_out {
            None => 0.0,
            Some(i) if i + 1 < seg.len() => trace.time[r.start + i + 1] - p0,
            Some(_) => f64::INFINITY,
        };
        m.settling_time = m.settling_time.max(settle);
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use wafer_core::trajectory::TrajectoryParams;

    /// A trace with error e(t) and current u(t); the true error is e(t) / 2.
    fn trace_of(traj: &Trajectory, f: impl Fn(f64) -> (f64, f64)) -> Trace {
        let n = (traj.duration() / 1e-3).round() as usize;
        let mut t = Trace::default();
        for k in 0..=n {
            let time = k as f64 * 1e-3;
            let (e, u) = f(time);
            t.time.push(time);
            t.error.push(e);
            t.true_error.push(e / 2.0);
            t.current.push(u);
        }
        t
    }

    #[test]
    fn closed_form_values() {
        let traj = Trajectory::new(TrajectoryParams::default()).unwrap();
        // Constant error 2 um and a square-wave current +-1 A.
        let tr = trace_of(&traj, |t| (2e-6, if (t * 1e3).round() as i64 % 2 == 0 { 1.0 } else { -1.0 }));
        let m = compute(&tr, &traj, &MetricSettings::default());
        assert!((m.rms_error - 2e-6).abs() < 1e-18);
        assert!((m.peak_error - 2e-6).abs() < 1e-18);
        assert!((m.rms_true_error - 1e-6).abs() < 1e-18);
        assert!((m.peak_true_error - 1e-6).abs() < 1e-18);
        assert!((m.ma - 2e-6).abs() < 1e-15);
        assert!(m.msd < 1e-12);
        assert!((m.rms_current - 1.0).abs() < 1e-12);
        assert_eq!(m.peak_current, 1.0);
        assert!((m.chattering - 2.0 * (tr.time.len() - 1) as f64).abs() < 1e-9);
        assert_eq!(m.saturation_duty, 0.0);
        // 2 um never settles into the 1 um band.
        assert_eq!(m.settling_time, f64::INFINITY);
    }

    #[test]
    fn settling_and_saturation() {
        let traj = Trajectory::new(TrajectoryParams::default()).unwrap();
        let (_, after) = phases(&traj);
        let first = after[0].0;
        // An error of 5 um that decays to zero 20 ms after each phase start.
        let tr = trace_of(&traj, |t| {
            let near = after.iter().any(|&(p0, _)| t >= p0 && t < p0 + 0.02);
            (if near { 5e-6 } else { 0.0 }, 3.0)
        });
        let m = compute(&tr, &traj, &MetricSettings::default());
        assert!((m.settling_time - 0.02).abs() < 1.5e-3, "{}", m.settling_time);
        assert_eq!(m.saturation_duty, 1.0);
        assert!(first > 0.0);
        // MSD of a window containing a 5 um pulse of 20 of 250 samples.
        let p: f64 = 20.0 / 250.0;
        let expected = 5e-6 * (p * (1.0 - p)).sqrt();
        assert!((m.msd - expected).abs() < 0.05 * expected, "{} vs {expected}", m.msd);
    }
}
