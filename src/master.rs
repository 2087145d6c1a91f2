//! The native co-simulation master: trajectory -> controller <- plant, controller -> plant,
//! driven through the exported archives' C API.
//!
//! Jacobi scheme with a fixed communication step h: at each point t_n = n h every output
//! is read, every input is set from the outputs at t_n, then every slave steps from t_n
//! to t_{n+1}. The controller has no direct feedthrough (its output at t_n is the command
//! computed at t_{n-1}), so no algebraic loop arises and the order of the steps does not
//! matter. Communication points are counted as integers (t_n = n h).

use crate::description::Start;
use crate::fmi2::host::{Fmu, HostError, Slave};
use std::collections::BTreeMap;
use std::path::Path;

/// The three archives of a loop, loaded.
pub struct LoopFmus {
    pub trajectory: Fmu,
    pub controller: Fmu,
    pub plant: Fmu,
}

impl LoopFmus {
    /// Loads `ScanTrajectory.fmu`, `WaferStageController.fmu` and `WaferStagePlant.fmu`
    /// from `dir`.
    pub fn open(dir: &Path) -> Result<Self, String> {
        Ok(LoopFmus {
            trajectory: Fmu::open(&dir.join("ScanTrajectory.fmu"))?,
            controller: Fmu::open(&dir.join("WaferStageController.fmu"))?,
            plant: Fmu::open(&dir.join("WaferStagePlant.fmu"))?,
        })
    }
}

/// Parameters set on each FMU before initialization, and the communication step.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopSetup {
    pub trajectory: BTreeMap<String, Start>,
    pub controller: BTreeMap<String, Start>,
    pub plant: BTreeMap<String, Start>,
    /// Communication step h [s].
    pub step: f64,
    /// Stop time [s]; `None`: the trajectory's duration.
    pub stop: Option<f64>,
}

impl Default for LoopSetup {
    fn default() -> Self {
        LoopSetup {
            trajectory: BTreeMap::new(),
            controller: BTreeMap::new(),
            plant: BTreeMap::new(),
            step: 1e-3,
            stop: None,
        }
    }
}

/// Signals recorded at every communication point.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    pub time: Vec<f64>,
    pub reference: Vec<f64>,
    pub reference_velocity: Vec<f64>,
    pub measured: Vec<f64>,
    pub position: Vec<f64>,
    /// Tracking error y - r [m].
    pub error: Vec<f64>,
    /// Controller output [A].
    pub current: Vec<f64>,
}

/// Summary figures of a trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// RMS of the tracking error [m].
    pub rms_error: f64,
    /// Largest |error| [m].
    pub peak_error: f64,
    /// RMS of the current [A].
    pub rms_current: f64,
}

impl Trace {
    /// The trace as CSV (`time,reference,measured,position,error,current`), every value
    /// in full precision.
    pub fn to_csv(&self) -> String {
        let mut out = String::from("time,reference,measured,position,error,current\n");
        for i in 0..self.time.len() {
            out.push_str(&format!(
                "{:e},{:e},{:e},{:e},{:e},{:e}\n",
                self.time[i],
                self.reference[i],
                self.measured[i],
                self.position[i],
                self.error[i],
                self.current[i]
            ));
        }
        out
    }

    /// RMS and peak error, RMS current over the whole trace.
    pub fn summary(&self) -> Summary {
        let n = self.error.len().max(1) as f64;
        Summary {
            rms_error: (self.error.iter().map(|e| e * e).sum::<f64>() / n).sqrt(),
            peak_error: self.error.iter().fold(0.0, |m, e| m.max(e.abs())),
            rms_current: (self.current.iter().map(|u| u * u).sum::<f64>() / n).sqrt(),
        }
    }
}

fn start<'a>(fmu: &'a Fmu, name: &str, params: &BTreeMap<String, Start>) -> Result<Slave<'a>, HostError> {
    let mut s = fmu.instantiate(name, false)?;
    for (k, v) in params {
        s.set_by_name(k, *v)?;
    }
    Ok(s)
}

/// Runs the closed loop and records it.
pub fn simulate(fmus: &LoopFmus, setup: &LoopSetup) -> Result<Trace, HostError> {
    let h = setup.step;
    if !(h.is_finite() && h > 0.0) {
        return Err(HostError(format!("communication step {h}; expected > 0")));
    }
    let tr = &fmus.trajectory;
    let ct = &fmus.controller;
    let pl = &fmus.plant;
    let mut traj = start(tr, "trajectory", &setup.trajectory)?;
    let mut ctrl = start(ct, "controller", &setup.controller)?;
    let mut plant = start(pl, "plant", &setup.plant)?;

    // Stop time: given, or the trajectory's duration (a calculated parameter).
    let stop = match setup.stop {
        Some(s) => s,
        None => {
            traj.setup_experiment(0.0, None)?;
            traj.enter_initialization_mode()?;
            let mut d = [0.0];
            traj.get_real(&[tr.real("duration")?], &mut d)?;
            traj.reset()?;
            for (k, v) in &setup.trajectory {
                traj.set_by_name(k, *v)?;
            }
            d[0]
        }
    };
    let steps = (stop / h).round() as u64;
    for s in [&mut traj, &mut ctrl, &mut plant] {
        s.setup_experiment(0.0, Some(steps as f64 * h))?;
        s.enter_initialization_mode()?;
        s.exit_initialization_mode()?;
    }
    let traj_out = [tr.real("position")?, tr.real("velocity")?, tr.real("acceleration")?];
    let plant_out = [pl.real("position_measured")?, pl.real("position")?];
    let ctrl_in = [
        ct.real("position_measured")?,
        ct.real("reference_position")?,
        ct.real("reference_velocity")?,
        ct.real("reference_acceleration")?,
    ];
    let ctrl_out = [ct.real("current")?];
    let plant_in = [pl.real("current")?];

    let n = steps as usize + 1;
    let mut trace = Trace {
        time: Vec::with_capacity(n),
        reference: Vec::with_capacity(n),
        reference_velocity: Vec::with_capacity(n),
        measured: Vec::with_capacity(n),
        position: Vec::with_capacity(n),
        error: Vec::with_capacity(n),
        current: Vec::with_capacity(n),
    };
    let (mut r, mut y, mut u) = ([0.0; 3], [0.0; 2], [0.0; 1]);
    for k in 0..=steps {
        let t = k as f64 * h;
        traj.get_real(&traj_out, &mut r)?;
        plant.get_real(&plant_out, &mut y)?;
        ctrl.get_real(&ctrl_out, &mut u)?;
        trace.time.push(t);
        trace.reference.push(r[0]);
        trace.reference_velocity.push(r[1]);
        trace.measured.push(y[0]);
        trace.position.push(y[1]);
        trace.error.push(y[0] - r[0]);
        trace.current.push(u[0]);
        if k == steps {
            break;
        }
        ctrl.set_real(&ctrl_in, &[y[0], r[0], r[1], r[2]])?;
        plant.set_real(&plant_in, &u)?;
        traj.do_step(t, h)?;
        ctrl.do_step(t, h)?;
        plant.do_step(t, h)?;
    }
    for s in [&mut traj, &mut ctrl, &mut plant] {
        s.terminate()?;
    }
    Ok(trace)
}
