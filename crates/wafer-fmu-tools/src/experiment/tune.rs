//! Fair tuning: each controller's gains optimised against the plant FMU, as the paper
//! says it tuned each controller "so that the best performance of each controller is
//! achieved".
//!
//! Nelder-Mead (argmin) over the logarithms of the gains (all positive), minimising the
//! worst RMS tracking error over a set of plants that spans the stated uncertainty range
//! `delta_A in [0.1, 0.5]`, `delta_B in [-0.3, 0]` (the four corners and the default
//! plant, delta_A = 0.3, delta_B = -0.15), Case 1, one noise seed. Subject to the current
//! limit: a run whose output sits at the limit for more than 0.5 % of the samples is
//! penalised in proportion to the excess, a diverging run costs 1 m. Gains leaving their
//! search box cost 1 m too. PID, a linear design, must also keep a phase margin of at least
//! 30 degrees on its design model (nominal plant, 1.5 samples of dead time): without it the
//! optimiser drives the crossover to about 100 Hz, where the margin is 6 degrees and the
//! sensitivity peak 22 dB, a loop no one would run on a machine.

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

/// Smallest phase margin [deg] a tuned PID must keep on its design model.
pub const PID_MIN_PHASE_MARGIN: f64 = 30.0;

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
            if p.phase_margin(1.5).is_none_or(|pm| pm < PID_MIN_PHASE_MARGIN) {
                return 1.0;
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
                    if m.rms_error.is_finite() {
                        m.rms_error * (1.0 + 100.0 * excess)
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
}

/// Tunes `controller` from `start` gains (the paper's when empty) with at most
/// `max_iters` Nelder-Mead iterations.
pub fn tune(
    fmus: &LoopFmus,
    traj: &Trajectory,
    controller: &str,
    start: &BTreeMap<String, f64>,
    base: LoopSetup,
    max_iters: u64,
    progress: Box<dyn Fn(usize, f64) + Sync + '_>,
) -> Result<Tuned, String> {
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
    })
}

/// The preset file the exporter accepts (`wafer-fmu export --config`).
pub fn preset_toml(t: &Tuned) -> String {
    let algorithm = CONTROLLERS.iter().find(|(n, _)| *n == t.controller).map(|(_, a)| *a).unwrap_or(4);
    let item = ["PID", "SMC", "FOSTA", "ANN_FSA"][(algorithm - 1) as usize];
    let mut s = format!(
        "# Tuned gains of {} (wafer-fmu tune --controller {}).\n\
         # Worst RMS error over {}: {:.4} um; with the start gains {:.4} um.\n\
         # Started from {}.\n\
         # {} cost evaluations. Regenerate with presets/regenerate.sh.\n[controller]\nalgorithm = \"{item}\"\n",
        t.controller,
        t.controller,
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
