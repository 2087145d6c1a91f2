//! Fair tuning: each controller's gains optimised against the plant FMU, as the paper
//! says it tuned each controller "so that the best performance of each controller is
//! achieved".
//!
//! Nelder-Mead (argmin) over the logarithms of the gains (all positive), minimising the
//! worst RMS tracking error (the measured error, measured position - reference, as Table 1;
//! `--objective true`: the stage's true error, true position - reference) over a set of plants that spans the stated uncertainty range
//! `delta_A in [0.1, 0.5]`, `delta_B in [-0.3, 0]` (the four corners and the default
//! plant, delta_A = 0.3, delta_B = -0.15), Case 1, one noise seed. Subject to the current
//! limit: a run whose output sits at the limit for more than 0.5 % of the samples is
//! penalised in proportion to the excess, a diverging run costs 1 m. Gains leaving their
//! search box cost 1 m too. PID, a linear design, must also keep a phase margin of at least
//! 30 degrees on its design model (nominal plant, 1.5 samples of dead time): without it the
//! optimiser drives the crossover to about 100 Hz, where the margin is 6 degrees and the
//! sensitivity peak 22 dB, a loop no one would run on a machine.
//!
//! With a plant of the user's (`tune --plant`) the design model says nothing about that
//! plant's margins (a resonance near the crossover takes them away), so PID's floors are
//! kept on the plant itself: its response is measured once through the FMU
//! (`crate::analyze::plant::measure_plant`) and every candidate's loop `z^-1 C(z) P_d` on it
//! must keep a phase margin of at least `--min-phase-margin` (30 deg) and a sensitivity peak
//! Ms of at most `--max-sensitivity` (2). A candidate below the floors costs
//! 1 m x (1 + the relative shortfall), which leads the search back above them; a result still
//! below them is an error that gives both the plant's and the nominal model's margins.

use super::metrics::{compute, MetricSettings};
use super::CONTROLLERS;
use crate::description::Start;
use crate::master::{simulate, LoopFmus, LoopSetup};
use argmin::core::{CostFunction, Error, Executor, State};
use argmin::solver::neldermead::NelderMead;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use wafer_core::trajectory::Trajectory;

/// Nominal model of the controller (`docs/model.md` §1.2): A_bar, B_bar, and the plant mass.
const A_BAR: f64 = -1.092;
const B_BAR: f64 = 3.9124;
const MASS: f64 = 10.0;

/// The (delta_A, delta_B) plants of the robustness set.
pub const ROBUST_SET: [(f64, f64); 5] = [(0.3, -0.15), (0.1, -0.3), (0.1, 0.0), (0.5, -0.3), (0.5, 0.0)];

/// Which error the tuner minimises the RMS of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Objective {
    /// The error as the sensor reads it, measured position - reference (Table 1's).
    #[default]
    Measured,
    /// The stage's true error, true position - reference (the mapped `position`).
    True,
}

impl Objective {
    /// Parses `--objective measured|true`.
    pub fn parse(text: &str) -> Result<Self, String> {
        match text.trim() {
            "measured" => Ok(Objective::Measured),
            "true" => Ok(Objective::True),
            t => Err(format!(
                "--objective {t}: expected measured (measured position - reference) or true (true position - reference)"
            )),
        }
    }

    /// "measured error" or "true error".
    pub fn words(self) -> &'static str {
        match self {
            Objective::Measured => "measured error",
            Objective::True => "true error",
        }
    }
}

/// Smallest phase margin [deg] a tuned PID must keep on its design model.
pub const PID_MIN_PHASE_MARGIN: f64 = 30.0;

/// Largest sensitivity peak Ms a tuned PID may have on a plant of the user's.
pub const PID_MAX_SENSITIVITY: f64 = 2.0;

/// The margin floors of a tuned PID.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Floors {
    /// Smallest phase margin [deg].
    pub min_phase_margin: f64,
    /// Largest sensitivity peak Ms (with a plant of the user's).
    pub max_sensitivity: f64,
}

impl Default for Floors {
    fn default() -> Self {
        Floors { min_phase_margin: PID_MIN_PHASE_MARGIN, max_sensitivity: PID_MAX_SENSITIVITY }
    }
}

impl Floors {
    /// Both floors in range: 0 <= PM < 90 deg, Ms > 1.
    pub fn check(&self) -> Result<(), String> {
        if !(self.min_phase_margin >= 0.0 && self.min_phase_margin < 90.0) {
            return Err(format!(
                "--min-phase-margin {}: expected a phase margin in [0, 90) degrees",
                self.min_phase_margin
            ));
        }
        if !(self.max_sensitivity > 1.0 && self.max_sensitivity.is_finite()) {
            return Err(format!(
                "--max-sensitivity {}: expected a finite sensitivity peak above 1 (Ms = max |1/(1 + L)| >= 1)",
                self.max_sensitivity
            ));
        }
        Ok(())
    }

    /// How far `m` falls short of the floors, relative (0: above both).
    pub fn shortfall(&self, m: &crate::analyze::Margins) -> f64 {
        let pm = m.phase_margin().map_or(-180.0, |c| c.value);
        let ms = m.ms().unwrap_or(f64::INFINITY);
        let pm_short = (self.min_phase_margin - pm).max(0.0) / self.min_phase_margin.max(1.0);
        let ms_short =
            if ms.is_finite() { (ms - self.max_sensitivity).max(0.0) / self.max_sensitivity } else { 10.0 };
        pm_short + ms_short
    }
}

/// The PID's margins on the plant and on the nominal model, in words.
pub fn margins_words(
    p: &wafer_core::control::pid::PidParams,
    plant: &crate::analyze::plant::PlantResponse,
) -> String {
    let words = |m: &crate::analyze::Margins| {
        format!(
            "PM {} at {}, Ms {}",
            m.phase_margin().map_or("none".into(), |c| format!("{:.2} deg", c.value)),
            m.phase_margin().map_or("-".into(), |c| format!("{:.2} Hz", crate::analyze::hz(c.w))),
            m.ms().map_or("none".into(), |x| format!("{x:.3}"))
        )
    };
    let on_plant = crate::analyze::plant::pid_margins(p, plant);
    let nominal = crate::analyze::margins(&crate::analyze::pid_loop(p).2);
    format!("on the plant {}: {}; on the nominal model: {}", plant.plant, words(&on_plant), words(&nominal))
}

/// Largest allowed saturation duty before the penalty starts.
pub const SATURATION_ALLOWANCE: f64 = 0.005;

/// Gains tuned per controller: (parameter, lower bound, upper bound). The start point is
/// the paper's value unless given.
pub fn tuned_gains(controller: &str) -> Result<&'static [(&'static str, f64, f64)], String> {
    match controller {
        "PID" => Ok(&[("pid_crossover_frequency", 1.0, 150.0)]),
        "SMC" => {
            Ok(&[("smc_lambda", 5.0, 2000.0), ("smc_gain", 0.01, 100.0), ("smc_boundary_layer", 1e-5, 1.0)])
        }
        "FOSTA" => Ok(&[("alpha1", 1e-6, 10.0), ("alpha2", 5.0, 2000.0), ("h1", 1.0, 5e4), ("h2", 0.1, 1e5)]),
        "ANN-FSA" => Ok(&[
            ("alpha1", 1e-6, 10.0),
            ("alpha2", 5.0, 2000.0),
            ("h1", 1.0, 5e4),
            ("h2", 0.1, 1e5),
            // Down to 1e-9: the search may switch the network off (gamma -> 0 is FOSTA), so a
            // tuned ANN-FSA that beats FOSTA does so by its network, not by the search box.
            ("gamma", 1e-9, 1e4),
        ]),
        other => Err(format!("unknown controller {other}; expected PID, SMC, FOSTA or ANN-FSA")),
    }
}

/// The plant parameters of a (delta_A, delta_B) pair.
pub fn plant_of(delta_a: f64, delta_b: f64) -> BTreeMap<String, Start> {
    BTreeMap::from([
        ("viscous_friction".to_string(), Start::Real(-A_BAR * (1.0 + delta_a) * MASS)),
        ("force_constant".to_string(), Start::Real(B_BAR * (1.0 + delta_b) * MASS)),
    ])
}

/// The tuning problem of one controller.
pub struct Problem<'a> {
    pub fmus: &'a LoopFmus,
    pub traj: &'a Trajectory,
    pub controller: &'static str,
    pub algorithm: i32,
    pub base: LoopSetup,
    pub gains: &'static [(&'static str, f64, f64)],
    /// The plant parameter sets whose worst RMS is the cost: the robustness set for this
    /// project's plant; the user's plant as it is set up otherwise.
    pub plants: Vec<BTreeMap<String, Start>>,
    /// PID's margin floors, and the plant's response they are kept on (`None`: the design
    /// model, with the phase-margin floor only).
    pub floors: Floors,
    pub plant_response: Option<crate::analyze::plant::PlantResponse>,
    /// The error whose RMS is the cost.
    pub objective: Objective,
    pub evaluations: AtomicUsize,
    pub best: Mutex<(f64, Vec<f64>)>,
    pub progress: Box<dyn Fn(usize, f64) + Sync + 'a>,
}

impl Problem<'_> {
    /// Gains from the optimiser's coordinates (logarithms).
    pub fn gains_of(&self, x: &[f64]) -> BTreeMap<String, Start> {
        self.gains.iter().zip(x).map(|((n, _, _), v)| (n.to_string(), Start::Real(v.exp()))).collect()
    }

    /// Worst RMS error over the robustness set, with the penalties, for gains `g`.
    pub fn evaluate(&self, g: &BTreeMap<String, Start>) -> f64 {
        if self.controller == "PID" {
            let fc = match g.get("pid_crossover_frequency") {
                Some(Start::Real(x)) => *x,
                _ => 30.0,
            };
            let p = wafer_core::control::pid::PidParams { crossover_frequency: fc, ..Default::default() };
            match &self.plant_response {
                Some(plant) => {
                    let short = self.floors.shortfall(&crate::analyze::plant::pid_margins(&p, plant));
                    if short > 0.0 {
                        return 1.0 + short;
                    }
                }
                None => {
                    if p.phase_margin(1.5).is_none_or(|pm| pm < self.floors.min_phase_margin) {
                        return 1.0;
                    }
                }
            }
        }
        let mut worst: f64 = 0.0;
        for plant in &self.plants {
            let mut s = self.base.clone();
            s.controller.insert("algorithm".into(), Start::Integer(self.algorithm));
            s.controller.extend(g.iter().map(|(k, v)| (k.clone(), *v)));
            s.plant.extend(plant.iter().map(|(k, v)| (k.clone(), *v)));
            let cost = match simulate(self.fmus, &s) {
                Ok(trace) => {
                    let m = compute(&trace, self.traj, &MetricSettings::default());
                    let excess = (m.saturation_duty - SATURATION_ALLOWANCE).max(0.0);
                    let rms = match self.objective {
                        Objective::Measured => m.rms_error,
                        Objective::True => m.rms_true_error,
                    };
                    if rms.is_finite() {
                        rms * (1.0 + 100.0 * excess)
                    } else {
                        1.0
                    }
                }
                Err(_) => 1.0,
            };
            worst = worst.max(cost);
        }
        worst
    }
}

impl CostFunction for Problem<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, x: &Vec<f64>) -> Result<f64, Error> {
        let inside = self.gains.iter().zip(x).all(|((_, lo, hi), v)| v.exp() >= *lo && v.exp() <= *hi);
        // In micrometres: Nelder-Mead's stopping test (standard deviation of the simplex's
        // costs below 1e-4) is absolute.
        let c = 1e6 * if inside { self.evaluate(&self.gains_of(x)) } else { 1.0 };
        let n = self.evaluations.fetch_add(1, Ordering::Relaxed) + 1;
        if let Ok(mut b) = self.best.lock() {
            if c < b.0 {
                *b = (c, x.clone());
            }
            (self.progress)(n, b.0 * 1e-6);
        }
        Ok(c)
    }
}

/// Result of a tuning run.
#[derive(Debug, Clone, PartialEq)]
pub struct Tuned {
    pub controller: &'static str,
    /// What the cost is the worst case over.
    pub plants: String,
    pub gains: BTreeMap<String, Start>,
    pub start_cost: f64,
    pub cost: f64,
    pub evaluations: usize,
    /// Where the search started (written into the preset's header).
    pub start: String,
    /// The error whose RMS was minimised.
    pub objective: Objective,
}

/// Tunes `controller` from `start` gains (the paper's when empty) with at most
/// `max_iters` Nelder-Mead iterations, PID's phase margin kept on its design model.
pub fn tune(
    fmus: &LoopFmus,
    traj: &Trajectory,
    controller: &str,
    start: &BTreeMap<String, f64>,
    base: LoopSetup,
    max_iters: u64,
    progress: Box<dyn Fn(usize, f64) + Sync + '_>,
) -> Result<Tuned, String> {
    tune_with(
        fmus,
        traj,
        controller,
        start,
        base,
        max_iters,
        Floors::default(),
        Objective::Measured,
        None,
        progress,
    )
}

/// [`tune`] with PID's margin floors, kept on `plant_response` when given (else the
/// phase-margin floor on the design model), minimising the RMS of the `objective` error. A
/// PID result below the floors is an error that names the margins on the plant and on the
/// nominal model.
#[allow(clippy::too_many_arguments)]
pub fn tune_with(
    fmus: &LoopFmus,
    traj: &Trajectory,
    controller: &str,
    start: &BTreeMap<String, f64>,
    base: LoopSetup,
    max_iters: u64,
    floors: Floors,
    objective: Objective,
    plant_response: Option<crate::analyze::plant::PlantResponse>,
    progress: Box<dyn Fn(usize, f64) + Sync + '_>,
) -> Result<Tuned, String> {
    floors.check()?;
    let gains = tuned_gains(controller)?;
    let (name, algorithm) =
        CONTROLLERS.iter().copied().find(|(n, _)| *n == controller).ok_or("unknown controller")?;
    let meta =
        crate::description::ModelMeta::by_identifier("WaferStageController").ok_or("no controller model")?;
    let x0: Vec<f64> = gains
        .iter()
        .map(|(n, _, _)| {
            let paper = match meta.by_name(n).and_then(|v| v.start) {
                Some(Start::Real(x)) => x,
                _ => 1.0,
            };
            start.get(*n).copied().unwrap_or(paper).ln()
        })
        .collect();
    let (plants, plants_label) = if fmus.plant_is_ours {
        (
            ROBUST_SET.iter().map(|&(da, db)| plant_of(da, db)).collect(),
            "the robustness set delta_A in [0.1, 0.5], delta_B in [-0.3, 0]\n# (corners and default plant, Case 1, seed 1)"
                .to_string(),
        )
    } else {
        (
            vec![BTreeMap::new()],
            match (fmus.plant.interface(), fmus.plant.description().is_fmi3()) {
                (crate::import::description::Interface::CoSimulation, false) => {
                    format!("the plant {} as set up (Case 1)", fmus.plant.description().model_name)
                }
                _ => format!("the plant {} as set up (Case 1)", fmus.plant_summary()),
            },
        )
    };
    let problem = Problem {
        fmus,
        traj,
        controller: name,
        algorithm,
        base,
        gains,
        plants,
        floors,
        plant_response,
        objective,
        evaluations: AtomicUsize::new(0),
        best: Mutex::new((f64::INFINITY, x0.clone())),
        progress,
    };
    let start_cost = problem.evaluate(&problem.gains_of(&x0));
    // Initial simplex: the start and one vertex per gain, 0.5 (a factor 1.65) away in log.
    let mut simplex = vec![x0.clone()];
    for i in 0..x0.len() {
        let mut v = x0.clone();
        v[i] += if x0.len() == 1 { 1.0 } else { 0.5 };
        simplex.push(v);
    }
    let solver = NelderMead::new(simplex).with_sd_tolerance(1e-4).map_err(|e| e.to_string())?;
    let res = Executor::new(problem, solver)
        .configure(|s| s.max_iters(max_iters))
        .run()
        .map_err(|e| format!("the optimiser failed: {e}"))?;
    let best_x = res.state().get_best_param().cloned().unwrap_or(x0);
    let problem = res.problem.problem.as_ref().ok_or("the optimiser lost its problem")?;
    let cost = res.state().get_best_cost() * 1e-6;
    if let (Some(plant), "PID") = (&problem.plant_response, name) {
        let fc = match problem.gains_of(&best_x).get("pid_crossover_frequency") {
            Some(Start::Real(x)) => *x,
            _ => 30.0,
        };
        let p = wafer_core::control::pid::PidParams { crossover_frequency: fc, ..Default::default() };
        if floors.shortfall(&crate::analyze::plant::pid_margins(&p, plant)) > 0.0 {
            return Err(format!(
                "PID: no gains within {} evaluations keep the floors (phase margin >= {} deg, Ms <= {}); the best, \
                 pid_crossover_frequency = {fc} Hz, has {}",
                problem.evaluations.load(Ordering::Relaxed),
                floors.min_phase_margin,
                floors.max_sensitivity,
                margins_words(&p, plant)
            ));
        }
    }
    Ok(Tuned {
        controller: name,
        plants: plants_label,
        gains: problem.gains_of(&best_x),
        start_cost,
        cost,
        evaluations: problem.evaluations.load(Ordering::Relaxed),
        start: if start.is_empty() {
            "the paper's gains".into()
        } else {
            let mut v: Vec<String> = start.iter().map(|(k, x)| format!("{k} = {x}")).collect();
            v.sort();
            v.join(", ")
        },
        objective,
    })
}

/// The preset file the exporter accepts (`wafer-fmu export --config`).
pub fn preset_toml(t: &Tuned) -> String {
    let algorithm = CONTROLLERS.iter().find(|(n, _)| *n == t.controller).map(|(_, a)| *a).unwrap_or(4);
    let item = ["PID", "SMC", "FOSTA", "ANN_FSA"][(algorithm - 1) as usize];
    let mut s = format!(
        "# Tuned gains of {} (wafer-fmu tune --controller {}).\n\
         # Worst RMS {}over {}: {:.4} um; with the start gains {:.4} um.\n\
         # Started from {}.\n\
         # {} cost evaluations. Regenerate with presets/regenerate.sh.\n[controller]\nalgorithm = \"{item}\"\n",
        t.controller,
        t.controller,
        match t.objective {
            Objective::Measured => "error ",
            Objective::True => "true error (true position - reference) ",
        },
        t.plants,
        t.cost * 1e6,
        t.start_cost * 1e6,
        t.start,
        t.evaluations
    );
    for (k, v) in &t.gains {
        s.push_str(&format!("{k} = {v}\n"));
    }
    s
}
