//! The native co-simulation master: trajectory -> controller <- plant, controller -> plant,
//! driven through the exported archives' C API.
//!
//! Jacobi scheme with a fixed communication step h: at each point t_n = n h every output
//! is read, every input is set from the outputs at t_n, then every slave steps from t_n
//! to t_{n+1}. The controller has no direct feedthrough (its output at t_n is the command
//! computed at t_{n-1}), so no algebraic loop arises and the order of the steps does not
//! matter. Communication points are counted as integers (t_n = n h).
//!
//! The plant may be any FMU of FMI 2.0 or 3.0, Co-Simulation or Model Exchange (a design
//! team's own stage model): [`PlantMap`] says which of its variables take the roles of the
//! loop, each with a factor to SI units. The plant receives `current x factor`; the
//! controller receives `position_measured x factor` [m]; `position x factor` [m] is the
//! stage's true position (the measured one again when the plant has none mapped). The
//! trace is in SI units and carries both errors, named apart:
//!
//! * `error` e_n = y_n - r_n, the measured position minus the reference: the error as the
//!   sensor reads it, what the paper's testbed and Table 1 report;
//! * `true_error` e*_n = x_n - r_n, the true position minus the reference: the stage's
//!   error. For a sensor that is sampled, held, quantised or noisy the two differ (a
//!   0.25 ms hold is 8 um at 32 mm/s).
//!
//! The loop drives the plant through one small interface, [`Plant`] (set the input at
//! t_n, advance to t_n+1, read the outputs, terminate), with two rooms behind it:
//! [`cs`], a Co-Simulation plant that steps itself (doStep), and [`me`], a Model Exchange
//! plant that the master integrates ([`solver`]) and whose events it handles. [`linearize`]
//! gives the A, B, C, D matrices of a Model Exchange plant at an operating point.

pub mod clocked;
pub mod cs;
pub mod linearize;
pub mod me;
pub mod request;
pub mod solver;

use crate::description::{Kind, Start};
use crate::import::any::{AnyFmu, AnySlave};
use crate::import::description::{Description, Interface};
use crate::import::host::HostError;
pub use clocked::ControllerInterface;
use solver::Tolerances;
use std::collections::BTreeMap;
use std::path::Path;

/// A plant as the loop sees it, whatever its interface.
pub trait Plant {
    /// Initialization for an experiment from 0 to `stop`; afterwards the plant is ready to
    /// advance.
    fn initialize(&mut self, stop: f64) -> Result<(), HostError>;
    /// The raw values of the position_measured and position variables at the current
    /// communication point.
    fn outputs(&mut self, y: &mut [f64; 2]) -> Result<(), HostError>;
    /// The input (the current times its factor) from communication point `t` on.
    fn set_input(&mut self, t: f64, value: f64) -> Result<(), HostError>;
    /// From communication point `t` to `t + h`.
    fn advance(&mut self, t: f64, h: f64) -> Result<(), HostError>;
    fn terminate(&mut self) -> Result<(), HostError>;
}

/// The value reference of the plant's input `name` and whether it is an FMI 3.0 Float32.
pub(crate) fn input_port(fmu: &AnyFmu, name: &str) -> Result<(u32, bool), HostError> {
    match fmu.description().variable(name) {
        Some(v) if v.type_name == "Float32" => Ok((v.value_reference, true)),
        _ => fmu.real(name).map(|vr| (vr, false)),
    }
}

/// An instance of the plant `fmu` with its start values `params` set, and the value
/// references of its outputs [position_measured, position] and of its input (whether it is
/// an FMI 3.0 Float32), as both interfaces need them.
pub(crate) fn instantiate_plant<'a>(
    fmu: &'a AnyFmu,
    map: &PlantMap,
    params: &BTreeMap<String, Start>,
    logging: bool,
) -> Result<(AnySlave<'a>, [u32; 2], u32, bool), HostError> {
    let mut s = fmu.instantiate("plant", logging)?;
    for (k, v) in params {
        s.set_by_name(k, *v)?;
    }
    let true_position = map.position.as_ref().unwrap_or(&map.position_measured);
    let out = [fmu.real(&map.position_measured.name)?, fmu.real(&true_position.name)?];
    let (input, input_f32) = input_port(fmu, &map.current.name)?;
    Ok((s, out, input, input_f32))
}

/// How the plant archive is run: which interface (`None`: Co-Simulation when the archive
/// has it, else Model Exchange), and the tolerances of the integrator for Model Exchange.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantOptions {
    pub interface: Option<Interface>,
    pub tolerances: Tolerances,
}

impl PlantOptions {
    /// Parses `--plant-interface cs|me`.
    pub fn parse_interface(text: &str) -> Result<Interface, String> {
        match text.trim() {
            "cs" => Ok(Interface::CoSimulation),
            "me" => Ok(Interface::ModelExchange),
            t => Err(format!("--plant-interface {t}: expected cs (Co-Simulation) or me (Model Exchange)")),
        }
    }
}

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
        "the true position x FACTOR [m], for the true error (optional; default: the measured one)",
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
            let causality = ROLES.iter().find(|r| r.0 == role).map(|r| r.1).unwrap_or("output");
            // FMI 3.0: a Float64, or for the current (an input in A) also a Float32; a Float32
            // position would resolve only about 3e-8 m at 0.3 m.
            let float32_ok = d.is_fmi3() && role == "current";
            let want = match (d.is_fmi3(), float32_ok) {
                (false, _) => format!("Real {causality}"),
                (true, true) => format!("Float64 or Float32 {causality}"),
                (true, false) => {
                    format!("Float64 {causality} (a Float32 resolves only about 3e-8 m at 0.3 m)")
                }
            };
            let Some(v) = d.variable(&port.name) else {
                return Err(format!(
                    "--map {role}={}: the plant {} has no variable {:?}; role {role} needs a {want}; {}",
                    port.name,
                    d.model_name,
                    port.name,
                    lists()
                ));
            };
            if v.causality != causality {
                return Err(format!(
                    "--map {role}={}: {} is a{} {} of the plant; role {role} needs a {want}; {}",
                    port.name,
                    port.name,
                    if v.causality.starts_with(['a', 'e', 'i', 'o', 'u']) { "n" } else { "" },
                    v.causality,
                    lists()
                ));
            }
            if v.kind != Some(Kind::Real) && !(float32_ok && v.type_name == "Float32") {
                return Err(format!(
                    "--map {role}={}: {} is of type {}; role {role} needs a {want}; {}",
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
    /// The interface the plant was opened for, and the Model Exchange tolerances.
    pub plant_options: PlantOptions,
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
            plant_options: PlantOptions::default(),
        })
    }

    /// Checks a foreign plant and its mapping without loading its binary, for the default
    /// interface ([`LoopFmus::check_plant_as`]).
    pub fn check_plant(plant: &Path, map: &PlantMap) -> Result<Description, String> {
        Self::check_plant_as(plant, map, None).map(|(d, _)| d)
    }

    /// Checks a foreign plant and its mapping without loading its binary: FMI 2.0 or 3.0,
    /// the interface asked for (`None`: Co-Simulation when the archive has it, else Model
    /// Exchange) declared, a binary of it for this platform, every mapped name an input or
    /// output of the type its role needs. Returns the description and the interface taken.
    pub fn check_plant_as(
        plant: &Path,
        map: &PlantMap,
        interface: Option<Interface>,
    ) -> Result<(Description, Interface), String> {
        let at = |e: String| format!("--plant {}: {e}", plant.display());
        let (d, entries) = Description::read_archive(plant)?;
        if !(d.is_fmi3() || d.fmi_version == "2.0") {
            return Err(at(format!(
                "{} is an FMI {:?} FMU; expected FMI 2.0 or 3.0 (Co-Simulation or Model Exchange)",
                d.model_name, d.fmi_version
            )));
        }
        let version = if d.is_fmi3() { "3.0" } else { "2.0" };
        let taken = match interface {
            Some(i) => {
                let offered = match i {
                    Interface::CoSimulation => d.co_simulation.is_some(),
                    Interface::ModelExchange => d.model_exchange.is_some(),
                };
                if !offered {
                    return Err(at(format!(
                        "--plant-interface {}: {} offers no FMI {version} {} interface; it declares {} \
                         (use --plant-interface {}{})",
                        if i == Interface::CoSimulation { "cs" } else { "me" },
                        d.model_name,
                        i.name(),
                        d.interfaces(),
                        if i == Interface::CoSimulation { "me" } else { "cs" },
                        if i == Interface::CoSimulation { ", or leave it out" } else { "" },
                    )));
                }
                i
            }
            None if d.co_simulation.is_some() => Interface::CoSimulation,
            None if d.model_exchange.is_some() => Interface::ModelExchange,
            None => {
                return Err(at(format!(
                    "{} declares neither CoSimulation nor ModelExchange; expected FMI {version} \
                     Co-Simulation or Model Exchange",
                    d.model_name
                )))
            }
        };
        let ext = crate::import::host::library_extension();
        let platform = if d.is_fmi3() {
            crate::import::host3::platform_folder()
        } else {
            crate::import::host::platform_folder()
        };
        match (taken, d.is_fmi3()) {
            (Interface::CoSimulation, false) => d.check_co_simulation(&entries, platform, ext),
            (Interface::CoSimulation, true) => d.check_co_simulation3(&entries, platform, ext),
            (Interface::ModelExchange, _) => d.check_model_exchange(&entries, platform, ext),
        }
        .map_err(at)?;
        map.check(&d).map_err(at)?;
        Ok((d, taken))
    }

    /// The trajectory and controller of `dir` with the user's plant, checked first, run as
    /// Co-Simulation when it has that interface.
    pub fn with_plant(dir: &Path, plant: &Path, map: PlantMap) -> Result<Self, String> {
        Self::with_plant_options(dir, plant, map, PlantOptions::default())
    }

    /// [`LoopFmus::with_plant`] with the interface and tolerances given; the options kept
    /// name the interface taken.
    pub fn with_plant_options(
        dir: &Path,
        plant: &Path,
        map: PlantMap,
        options: PlantOptions,
    ) -> Result<Self, String> {
        let (_, interface) = Self::check_plant_as(plant, &map, options.interface)?;
        Ok(LoopFmus {
            trajectory: AnyFmu::open(&dir.join("ScanTrajectory.fmu"))?,
            controller: AnyFmu::open(&dir.join("WaferStageController.fmu"))?,
            plant: AnyFmu::open_as(plant, interface).map_err(|e| {
                let as_what = match interface {
                    Interface::CoSimulation => "Co-Simulation",
                    Interface::ModelExchange => "Model Exchange",
                };
                format!("--plant {} as {as_what}: {e}", plant.display())
            })?,
            plant_map: map,
            plant_is_ours: false,
            plant_options: PlantOptions { interface: Some(interface), ..options },
        })
    }

    /// What runs the plant, in words: "WaferStagePlant, FMI 3.0 Model Exchange (integrated
    /// by DOPRI5 / DOP853 / Radau IIA, rtol 1e-10, atol 1e-12)".
    pub fn plant_summary(&self) -> String {
        let d = self.plant.description();
        let version = if d.is_fmi3() { "3.0" } else { "2.0" };
        match self.plant.interface() {
            Interface::CoSimulation => format!("{}, FMI {version} Co-Simulation", d.model_name),
            Interface::ModelExchange => format!(
                "{}, FMI {version} Model Exchange (integrated by {}, rtol {:e}, atol {:e})",
                d.model_name,
                solver::DEFAULT_SOLVER,
                self.plant_options.tolerances.rtol,
                self.plant_options.tolerances.atol
            ),
        }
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
    /// How the controller is driven: Co-Simulation without clocks, or (FMI 3.0) by its
    /// clock, with Event Mode or in Scheduled Execution ([`clocked`]).
    pub controller_interface: ControllerInterface,
}

impl Default for LoopSetup {
    fn default() -> Self {
        LoopSetup {
            trajectory: BTreeMap::new(),
            controller: BTreeMap::new(),
            plant: BTreeMap::new(),
            step: 1e-3,
            stop: None,
            controller_interface: ControllerInterface::CoSimulation,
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
    /// Tracking error as the sensor reads it, measured - reference, y - r [m].
    pub error: Vec<f64>,
    /// The stage's true tracking error, true position - reference, x - r [m] (the same as
    /// `error` when the plant has no true position mapped).
    pub true_error: Vec<f64>,
    /// Controller output [A].
    pub current: Vec<f64>,
}

/// Summary figures of a trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// RMS of the tracking error as measured, y - r [m].
    pub rms_error: f64,
    /// Largest |y - r| [m].
    pub peak_error: f64,
    /// RMS of the true tracking error, x - r [m].
    pub rms_true_error: f64,
    /// Largest |x - r| [m].
    pub peak_true_error: f64,
    /// RMS of the current [A].
    pub rms_current: f64,
}

impl Trace {
    /// The columns of [`Trace::to_csv`].
    pub const CSV_HEADER: &'static str = "time,reference,measured,position,error,true_error,current";

    /// The trace as CSV ([`Trace::CSV_HEADER`]), every value in full precision.
    pub fn to_csv(&self) -> String {
        let mut out = format!("{}\n", Self::CSV_HEADER);
        for i in 0..self.time.len() {
            out.push_str(&format!(
                "{:e},{:e},{:e},{:e},{:e},{:e},{:e}\n",
                self.time[i],
                self.reference[i],
                self.measured[i],
                self.position[i],
                self.error[i],
                self.true_error[i],
                self.current[i]
            ));
        }
        out
    }

    /// RMS and peak of both errors, RMS current over the whole trace.
    pub fn summary(&self) -> Summary {
        let n = self.error.len().max(1) as f64;
        let rms = |v: &[f64]| (v.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
        let peak = |v: &[f64]| v.iter().fold(0.0, |m: f64, e| m.max(e.abs()));
        Summary {
            rms_error: rms(&self.error),
            peak_error: peak(&self.error),
            rms_true_error: rms(&self.true_error),
            peak_true_error: peak(&self.true_error),
            rms_current: rms(&self.current),
        }
    }
}

impl Summary {
    /// The summary line of `wafer-fmu simulate`: `rms_error_m=... peak_error_m=...
    /// rms_true_error_m=... peak_true_error_m=... rms_current_a=...`, each value the
    /// shortest text that reads back to the same f64.
    pub fn line(&self) -> String {
        format!(
            "rms_error_m={:e} peak_error_m={:e} rms_true_error_m={:e} peak_true_error_m={:e} rms_current_a={:e}",
            self.rms_error, self.peak_error, self.rms_true_error, self.peak_true_error, self.rms_current
        )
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

/// The plant of the loop, through the interface it was opened for.
fn plant_of<'a>(fmus: &'a LoopFmus, setup: &LoopSetup) -> Result<Box<dyn Plant + 'a>, HostError> {
    let pl = &fmus.plant;
    // A foreign plant logs its reasons only with logging on; ours logs refusals anyway.
    let logging = !fmus.plant_is_ours;
    let map = &fmus.plant_map;
    Ok(match pl.interface() {
        Interface::CoSimulation => Box::new(cs::CsPlant::new(pl, map, &setup.plant, logging)?),
        Interface::ModelExchange => {
            Box::new(me::MePlant::new(pl, map, &setup.plant, logging, fmus.plant_options.tolerances)?)
        }
    })
}

/// The stop time: given, or the trajectory's duration (a calculated parameter, read in
/// Initialization Mode of `traj`, which is reset and given its start values again).
fn stop_time(traj: &mut AnySlave<'_>, tr: &AnyFmu, setup: &LoopSetup) -> Result<f64, HostError> {
    if let Some(s) = setup.stop {
        return Ok(s);
    }
    traj.enter_initialization_mode(0.0, None)?;
    let mut d = [0.0];
    traj.get_real(&[tr.real("duration")?], &mut d)?;
    traj.reset()?;
    for (k, v) in &setup.trajectory {
        traj.set_by_name(k, *v)?;
    }
    Ok(d[0])
}

impl Trace {
    /// An empty trace with room for `n` points.
    fn with_capacity(n: usize) -> Trace {
        Trace {
            time: Vec::with_capacity(n),
            reference: Vec::with_capacity(n),
            reference_velocity: Vec::with_capacity(n),
            measured: Vec::with_capacity(n),
            position: Vec::with_capacity(n),
            error: Vec::with_capacity(n),
            true_error: Vec::with_capacity(n),
            current: Vec::with_capacity(n),
        }
    }

    /// Records the point `t`: the reference `r`, the plant's outputs `y` (measured, true;
    /// in SI units) and the current `u`.
    fn record(&mut self, t: f64, r: &[f64; 3], y: &[f64; 2], u: f64) {
        self.time.push(t);
        self.reference.push(r[0]);
        self.reference_velocity.push(r[1]);
        self.measured.push(y[0]);
        self.position.push(y[1]);
        self.error.push(y[0] - r[0]);
        self.true_error.push(y[1] - r[0]);
        self.current.push(u);
    }
}

/// The plant's outputs at `t` in SI units: each raw value checked finite and times its
/// factor.
fn plant_outputs(plant: &mut dyn Plant, map: &PlantMap, t: f64, y: &mut [f64; 2]) -> Result<(), HostError> {
    plant.outputs(y).map_err(|e| HostError(format!("at t = {t} s, plant: {e}")))?;
    let true_position = map.position.as_ref().unwrap_or(&map.position_measured);
    for (i, port) in [&map.position_measured, true_position].into_iter().enumerate() {
        if !y[i].is_finite() {
            return Err(HostError(format!(
                "at t = {t} s, the plant's output {} = {} is not finite",
                port.name, y[i]
            )));
        }
        y[i] *= port.factor;
    }
    Ok(())
}

/// [`simulate`], calling `observe(k, steps)` at every communication point k = 0..=steps
/// before the slaves step (progress, a request to stop): an error it returns ends the run
/// with that error. The trace is the same as [`simulate`]'s. A clocked controller
/// ([`LoopSetup::controller_interface`] other than Co-Simulation) runs in
/// [`clocked::simulate`].
pub fn simulate_observed(
    fmus: &LoopFmus,
    setup: &LoopSetup,
    observe: &mut dyn FnMut(u64, u64) -> Result<(), HostError>,
) -> Result<Trace, HostError> {
    let h = setup.step;
    if !(h.is_finite() && h > 0.0) {
        return Err(HostError(format!("communication step {h}; expected > 0")));
    }
    if setup.controller_interface != ControllerInterface::CoSimulation {
        return clocked::simulate(fmus, setup, observe);
    }
    let tr = &fmus.trajectory;
    let ct = &fmus.controller;
    let mut traj = start(tr, "trajectory", &setup.trajectory, false)?;
    let mut ctrl = start(ct, "controller", &setup.controller, false)?;
    let map = &fmus.plant_map;
    let mut plant = plant_of(fmus, setup)?;
    let stop = stop_time(&mut traj, tr, setup)?;
    let steps = (stop / h).round() as u64;
    for s in [&mut traj, &mut ctrl] {
        s.enter_initialization_mode(0.0, Some(steps as f64 * h))?;
        s.exit_initialization_mode()?;
    }
    plant.initialize(steps as f64 * h).map_err(|e| HostError(format!("at t = 0 s, plant: {e}")))?;
    let traj_out = [tr.real("position")?, tr.real("velocity")?, tr.real("acceleration")?];
    let ctrl_in = [
        ct.real("position_measured")?,
        ct.real("reference_position")?,
        ct.real("reference_velocity")?,
        ct.real("reference_acceleration")?,
    ];
    let ctrl_out = [ct.real("current")?];

    let mut trace = Trace::with_capacity(steps as usize + 1);
    let (mut r, mut y, mut u) = ([0.0; 3], [0.0; 2], [0.0; 1]);
    let at = |t: f64, who: &str, e: HostError| HostError(format!("at t = {t} s, {who}: {e}"));
    for k in 0..=steps {
        observe(k, steps)?;
        let t = k as f64 * h;
        traj.get_real(&traj_out, &mut r)?;
        plant_outputs(plant.as_mut(), map, t, &mut y)?;
        ctrl.get_real(&ctrl_out, &mut u)?;
        trace.record(t, &r, &y, u[0]);
        if k == steps {
            break;
        }
        ctrl.set_real(&ctrl_in, &[y[0], r[0], r[1], r[2]])?;
        plant.set_input(t, u[0] * map.current.factor).map_err(|e| at(t, "plant", e))?;
        traj.do_step(t, h)?;
        ctrl.do_step(t, h)?;
        plant.advance(t, h).map_err(|e| at(t, "plant", e))?;
    }
    for s in [&mut traj, &mut ctrl] {
        s.terminate()?;
    }
    plant.terminate()?;
    Ok(trace)
}
