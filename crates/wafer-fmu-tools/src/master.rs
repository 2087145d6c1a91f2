//! The native co-simulation master: trajectory -> controller <- plant, controller -> plant,
//! driven through the exported archives' C API.
//!
//! Jacobi scheme with a fixed communication step h: at each point t_n = n h every output
//! is read, every input is set from the outputs at t_n, then every slave steps from t_n
//! to t_{n+1}. The controller has no direct feedthrough (its output at t_n is the command
//! computed at t_{n-1}), so no algebraic loop arises and the order of the steps does not
//! matter. Communication points are counted as integers (t_n = n h).
//!
//! The plant may be any FMI 2.0 Co-Simulation FMU (a design team's own stage model):
//! [`PlantMap`] says which of its variables take the roles of the loop, each with a
//! factor to SI units. The plant receives `current x factor`; the controller receives
//! `position_measured x factor` [m]; the metrics use `position x factor` [m] (or the
//! measured position when the plant has no true position). The trace is in SI units.

use crate::description::{Kind, Start};
use crate::import::any::{AnyFmu, AnySlave};
use crate::import::description::Description;
use crate::import::host::HostError;
use std::collections::BTreeMap;
use std::path::Path;

/// One role of the loop bound to a variable of the plant: `loop value = variable x factor`
/// for the plant's outputs, `variable = loop value x factor` for its input.
#[derive(Debug, Clone, PartialEq)]
pub struct Port {
    pub name: String,
    pub factor: f64,
}

/// The roles of the loop, each with the causality it needs in the plant.
pub const ROLES: [(&str, &str, &str); 3] = [
    ("current", "input", "the controller's output [A]; the plant receives current x FACTOR"),
    ("position_measured", "output", "the measured position; the controller receives it x FACTOR [m]"),
    (
        "position",
        "output",
        "the true position x FACTOR [m], for the metrics (optional; default: the measured one)",
    ),
];

/// Which variables of the plant take the loop's roles.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantMap {
    pub current: Port,
    pub position_measured: Port,
    pub position: Option<Port>,
}

impl PlantMap {
    /// The mapping of this project's `WaferStagePlant`: same names, factors 1.
    pub fn ours() -> Self {
        let port = |n: &str| Port { name: n.into(), factor: 1.0 };
        PlantMap {
            current: port("current"),
            position_measured: port("position_measured"),
            position: Some(port("position")),
        }
    }

    /// Parses `ROLE=NAME[*FACTOR]` entries (FACTOR 1 when left out). Roles not given keep
    /// the names of [`PlantMap::ours`], except `position`, which falls back to the measured
    /// position when a mapping is given without it.
    pub fn parse(entries: &[String]) -> Result<Self, String> {
        let roles: Vec<&str> = ROLES.iter().map(|r| r.0).collect();
        let mut given: BTreeMap<&str, Port> = BTreeMap::new();
        for entry in entries {
            let (role, target) = entry.split_once('=').ok_or_else(|| {
                format!("--map {entry}: expected ROLE=NAME[*FACTOR] with ROLE one of {}", roles.join(", "))
            })?;
            let role = role.trim();
            let role = *roles.iter().find(|r| **r == role).ok_or_else(|| {
                format!("--map {entry}: unknown role {role:?}; expected one of {}", roles.join(", "))
            })?;
            let (name, factor) = match target.split_once('*') {
                Some((n, f)) => {
                    let f = f.trim();
                    let x: f64 = f
                        .parse()
                        .map_err(|_| format!("--map {entry}: factor {f:?} is not a number; expected a finite number other than 0"))?;
                    (n.trim(), x)
                }
                None => (target.trim(), 1.0),
            };
            if name.is_empty() {
                return Err(format!("--map {entry}: no variable name; expected ROLE=NAME[*FACTOR]"));
            }
            if !(factor.is_finite() && factor != 0.0) {
                return Err(format!("--map {entry}: factor {factor}; expected a finite number other than 0"));
            }
            if given.insert(role, Port { name: name.into(), factor }).is_some() {
                return Err(format!("--map {entry}: role {role} is mapped twice"));
            }
        }
        let ours = Self::ours();
        let any = !given.is_empty();
        Ok(PlantMap {
            current: given.remove("current").unwrap_or(ours.current),
            position_measured: given.remove("position_measured").unwrap_or(ours.position_measured),
            position: given.remove("position").or(if any { None } else { ours.position }),
        })
    }

    /// The mapping as `ROLE=NAME*FACTOR` entries.
    pub fn entries(&self) -> Vec<(&'static str, &Port)> {
        let mut v = vec![("current", &self.current), ("position_measured", &self.position_measured)];
        if let Some(p) = &self.position {
            v.push(("position", p));
        }
        v
    }

    /// Checks every mapped name against the plant's description: present, a Real, with the
    /// causality its role needs. The error names the role, the variable and what was
    /// expected, and lists the plant's inputs and outputs.
    pub fn check(&self, d: &Description) -> Result<(), String> {
        let lists = || format!("the plant's inputs: {}; its outputs: {}", d.list("input"), d.list("output"));
        for (role, port) in self.entries() {
            let want = ROLES.iter().find(|r| r.0 == role).map(|r| r.1).unwrap_or("output");
            let Some(v) = d.variable(&port.name) else {
                return Err(format!(
                    "--map {role}={}: the plant {} has no variable {:?}; role {role} needs a Real {want}; {}",
                    port.name,
                    d.model_name,
                    port.name,
                    lists()
                ));
            };
            if v.causality != want {
                return Err(format!(
                    "--map {role}={}: {} is a{} {} of the plant; role {role} needs a Real {want}; {}",
                    port.name,
                    port.name,
                    if v.causality.starts_with(['a', 'e', 'i', 'o', 'u']) { "n" } else { "" },
                    v.causality,
                    lists()
                ));
            }
            if v.kind != Some(Kind::Real) {
                return Err(format!(
                    "--map {role}={}: {} is of type {}; role {role} needs a Real {want}; {}",
                    port.name,
                    port.name,
                    v.type_name,
                    lists()
                ));
            }
        }
        Ok(())
    }
}

/// The three archives of a loop, loaded, and the plant's mapping.
pub struct LoopFmus {
    pub trajectory: AnyFmu,
    pub controller: AnyFmu,
    pub plant: AnyFmu,
    pub plant_map: PlantMap,
    /// The plant is this project's `WaferStagePlant` (not a `--plant` of the user's).
    pub plant_is_ours: bool,
}

impl LoopFmus {
    /// Loads `ScanTrajectory.fmu`, `WaferStageController.fmu` and `WaferStagePlant.fmu`
    /// from `dir`, each FMI 2.0 or FMI 3.0 Co-Simulation.
    pub fn open(dir: &Path) -> Result<Self, String> {
        Ok(LoopFmus {
            trajectory: AnyFmu::open(&dir.join("ScanTrajectory.fmu"))?,
            controller: AnyFmu::open(&dir.join("WaferStageController.fmu"))?,
            plant: AnyFmu::open(&dir.join("WaferStagePlant.fmu"))?,
            plant_map: PlantMap::ours(),
            plant_is_ours: true,
        })
    }

    /// Checks a foreign plant and its mapping without loading its binary: FMI 2.0
    /// Co-Simulation, a binary for this platform, every mapped name an input or output of
    /// type Real as its role needs. An FMI 3.0 plant is refused (the loop's own FMI 3.0
    /// archives run from `dir`).
    pub fn check_plant(plant: &Path, map: &PlantMap) -> Result<Description, String> {
        let (d, entries) = Description::read_archive(plant)?;
        d.check_co_simulation(
            &entries,
            crate::import::host::platform_folder(),
            crate::import::host::library_extension(),
        )
        .map_err(|e| {
            let hint = if d.is_fmi3() {
                "; a --plant must be FMI 2.0 Co-Simulation (this project's own FMI 3.0 archives, \
                 WaferStagePlant.fmu included, run as a folder: simulate --fmus DIR)"
            } else {
                ""
            };
            format!("--plant {}: {e}{hint}", plant.display())
        })?;
        map.check(&d).map_err(|e| format!("--plant {}: {e}", plant.display()))?;
        Ok(d)
    }

    /// The trajectory and controller of `dir` with the user's plant, checked first.
    pub fn with_plant(dir: &Path, plant: &Path, map: PlantMap) -> Result<Self, String> {
        Self::check_plant(plant, &map)?;
        Ok(LoopFmus {
            trajectory: AnyFmu::open(&dir.join("ScanTrajectory.fmu"))?,
            controller: AnyFmu::open(&dir.join("WaferStageController.fmu"))?,
            plant: AnyFmu::open(plant)?,
            plant_map: map,
            plant_is_ours: false,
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

fn start<'a>(
    fmu: &'a AnyFmu,
    name: &str,
    params: &BTreeMap<String, Start>,
    logging: bool,
) -> Result<AnySlave<'a>, HostError> {
    let mut s = fmu.instantiate(name, logging)?;
    for (k, v) in params {
        s.set_by_name(k, *v)?;
    }
    Ok(s)
}

/// Runs the closed loop and records it.
pub fn simulate(fmus: &LoopFmus, setup: &LoopSetup) -> Result<Trace, HostError> {
    simulate_observed(fmus, setup, &mut |_, _| Ok(()))
}

/// [`simulate`], calling `observe(k, steps)` at every communication point k = 0..=steps
/// before the slaves step (progress, a request to stop): an error it returns ends the run
/// with that error. The trace is the same as [`simulate`]'s.
pub fn simulate_observed(
    fmus: &LoopFmus,
    setup: &LoopSetup,
    observe: &mut dyn FnMut(u64, u64) -> Result<(), HostError>,
) -> Result<Trace, HostError> {
    let h = setup.step;
    if !(h.is_finite() && h > 0.0) {
        return Err(HostError(format!("communication step {h}; expected > 0")));
    }
    let tr = &fmus.trajectory;
    let ct = &fmus.controller;
    let pl = &fmus.plant;
    let mut traj = start(tr, "trajectory", &setup.trajectory, false)?;
    let mut ctrl = start(ct, "controller", &setup.controller, false)?;
    // A foreign plant logs its reasons only with logging on; ours logs refusals anyway.
    let mut plant = start(pl, "plant", &setup.plant, !fmus.plant_is_ours)?;

    // Stop time: given, or the trajectory's duration (a calculated parameter).
    let stop = match setup.stop {
        Some(s) => s,
        None => {
            traj.enter_initialization_mode(0.0, None)?;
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
        s.enter_initialization_mode(0.0, Some(steps as f64 * h))?;
        s.exit_initialization_mode()?;
    }
    let traj_out = [tr.real("position")?, tr.real("velocity")?, tr.real("acceleration")?];
    let map = &fmus.plant_map;
    let true_position = map.position.as_ref().unwrap_or(&map.position_measured);
    let plant_out = [pl.real(&map.position_measured.name)?, pl.real(&true_position.name)?];
    let plant_factor = [map.position_measured.factor, true_position.factor];
    let ctrl_in = [
        ct.real("position_measured")?,
        ct.real("reference_position")?,
        ct.real("reference_velocity")?,
        ct.real("reference_acceleration")?,
    ];
    let ctrl_out = [ct.real("current")?];
    let plant_in = [pl.real(&map.current.name)?];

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
    let at = |t: f64, who: &str, e: HostError| HostError(format!("at t = {t} s, {who}: {e}"));
    for k in 0..=steps {
        observe(k, steps)?;
        let t = k as f64 * h;
        traj.get_real(&traj_out, &mut r)?;
        plant.get_real(&plant_out, &mut y).map_err(|e| at(t, "plant", e))?;
        ctrl.get_real(&ctrl_out, &mut u)?;
        for (i, port) in [&map.position_measured, true_position].into_iter().enumerate() {
            if !y[i].is_finite() {
                return Err(HostError(format!(
                    "at t = {t} s, the plant's output {} = {} is not finite",
                    port.name, y[i]
                )));
            }
            y[i] *= plant_factor[i];
        }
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
        plant.set_real(&plant_in, &[u[0] * map.current.factor]).map_err(|e| at(t, "plant", e))?;
        traj.do_step(t, h)?;
        ctrl.do_step(t, h)?;
        plant.do_step(t, h).map_err(|e| at(t, "plant", e))?;
    }
    for s in [&mut traj, &mut ctrl, &mut plant] {
        s.terminate()?;
    }
    Ok(trace)
}
