//! The paper's experiment (`docs/model.md` §6) run through the exported FMUs: four
//! controllers, Case 1 (no extra disturbance) and Case 2 (a_d = 0.03 m/s^2 at 1 Hz), over
//! several noise seeds, and Table 1 with the metrics beyond RMS.

pub mod metrics;
pub mod plots;
pub mod tune;

use crate::description::Start;
use crate::master::{simulate, LoopFmus, LoopSetup, Trace};
use metrics::{compute, MetricSettings, Metrics};
use std::collections::BTreeMap;
use wafer_core::trajectory::Trajectory;

/// The controllers of Table 1, with their `algorithm` value.
pub const CONTROLLERS: [(&str, i32); 4] = [("PID", 1), ("SMC", 2), ("FOSTA", 3), ("ANN-FSA", 4)];

/// Table 1 of the paper: (controller, Case 1 RMS, Case 2 RMS) in um, on the real testbed.
pub const PAPER_TABLE1: [(&str, f64, f64); 4] =
    [("PID", 7.43, 7.51), ("SMC", 9.12, 9.15), ("FOSTA", 6.71, 6.76), ("ANN-FSA", 4.95, 4.94)];

/// Case 2's disturbance amplitude [m/s^2] (`docs/model.md` §6.1: read as an acceleration).
pub const CASE2_DISTURBANCE: f64 = 0.03;

/// What to run.
#[derive(Debug, Clone, PartialEq)]
pub struct ExperimentSpec {
    /// Noise seeds; each (controller, case) runs once per seed.
    pub seeds: Vec<i32>,
    /// Overrides of the trajectory, plant and controller (common to all runs).
    pub base: LoopSetup,
    /// Extra controller parameters per controller name (the gain preset).
    pub gains: BTreeMap<String, BTreeMap<String, Start>>,
    /// Number of worker threads.
    pub threads: usize,
}

impl Default for ExperimentSpec {
    fn default() -> Self {
        ExperimentSpec {
            seeds: (1..=10).collect(),
            base: LoopSetup::default(),
            gains: BTreeMap::new(),
            threads: 2,
        }
    }
}

/// One run's result.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    pub controller: &'static str,
    /// 1 or 2.
    pub case: u8,
    pub seed: i32,
    pub metrics: Metrics,
    /// Kept for the first seed only (for the figures).
    pub trace: Option<Trace>,
}

/// The job list: (controller index, case, seed).
fn jobs(spec: &ExperimentSpec) -> Vec<(usize, u8, i32)> {
    let mut v = vec![];
    for c in 0..CONTROLLERS.len() {
        for case in [1u8, 2] {
            for &seed in &spec.seeds {
                v.push((c, case, seed));
            }
        }
    }
    v
}

/// The setup of one run.
pub fn setup_of(spec: &ExperimentSpec, controller: usize, case: u8, seed: i32) -> LoopSetup {
    let (name, algorithm) = CONTROLLERS[controller];
    let mut s = spec.base.clone();
    s.controller.insert("algorithm".into(), Start::Integer(algorithm));
    if let Some(g) = spec.gains.get(name) {
        s.controller.extend(g.iter().map(|(k, v)| (k.clone(), *v)));
    }
    s.plant.insert("noise_seed".into(), Start::Integer(seed));
    let a_d = if case == 2 { CASE2_DISTURBANCE } else { 0.0 };
    s.plant.insert("disturbance_amplitude".into(), Start::Real(a_d));
    s
}

/// Runs every (controller, case, seed) through the FMUs on `spec.threads` threads;
/// `progress` is called after each run with (done, total).
pub fn run(
    fmus: &LoopFmus,
    traj: &Trajectory,
    spec: &ExperimentSpec,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<RunResult>, String> {
    let jobs = jobs(spec);
    let total = jobs.len();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let first_seed = spec.seeds.first().copied();
    let results = std::sync::Mutex::new(Vec::with_capacity(total));
    let error = std::sync::Mutex::new(None::<String>);
    std::thread::scope(|scope| {
        for _ in 0..spec.threads.max(1) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                if i >= total || error.lock().map(|e| e.is_some()).unwrap_or(true) {
                    break;
                }
                let (c, case, seed) = jobs[i];
                let setup = setup_of(spec, c, case, seed);
                match simulate(fmus, &setup) {
                    Ok(trace) => {
                        let settings = MetricSettings::for_controller(&setup.controller);
                        let metrics = compute(&trace, traj, &settings);
                        let keep = Some(seed) == first_seed;
                        let r = RunResult {
                            controller: CONTROLLERS[c].0,
                            case,
                            seed,
                            metrics,
                            trace: keep.then_some(trace),
                        };
                        if let Ok(mut v) = results.lock() {
                            v.push((i, r));
                        }
                    }
                    Err(e) => {
                        if let Ok(mut slot) = error.lock() {
                            *slot = Some(format!("{} case {case} seed {seed}: {e}", CONTROLLERS[c].0));
                        }
                    }
                }
                let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                progress(d, total);
            });
        }
    });
    if let Some(e) = error.into_inner().unwrap_or(None) {
        return Err(e);
    }
    let mut v = results.into_inner().map_err(|_| "a worker thread panicked".to_string())?;
    v.sort_by_key(|(i, _)| *i);
    Ok(v.into_iter().map(|(_, r)| r).collect())
}

/// One row of Table 1: a controller in a case, over the seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub controller: &'static str,
    pub case: u8,
    pub runs: usize,
    pub rms_mean: f64,
    pub rms_std: f64,
    /// Means over the seeds of the other metrics.
    pub mean: Metrics,
    /// Fraction of seeds whose peak error lies in a velocity transition.
    pub peak_in_transition: f64,
}

/// Table 1 rows in the order of [`CONTROLLERS`], Case 1 then Case 2.
pub fn table(results: &[RunResult]) -> Vec<Row> {
    let mut rows = vec![];
    for (name, _) in CONTROLLERS {
        for case in [1u8, 2] {
            let ms: Vec<&Metrics> = results
                .iter()
                .filter(|r| r.controller == name && r.case == case)
                .map(|r| &r.metrics)
                .collect();
            if ms.is_empty() {
                continue;
            }
            let n = ms.len() as f64;
            let avg = |f: &dyn Fn(&Metrics) -> f64| ms.iter().map(|m| f(m)).sum::<f64>() / n;
            let rms_mean = avg(&|m| m.rms_error);
            let var = if ms.len() > 1 {
                ms.iter().map(|m| (m.rms_error - rms_mean).powi(2)).sum::<f64>() / (n - 1.0)
            } else {
                0.0
            };
            rows.push(Row {
                controller: name,
                case,
                runs: ms.len(),
                rms_mean,
                rms_std: var.sqrt(),
                mean: Metrics {
                    rms_error: rms_mean,
                    peak_error: avg(&|m| m.peak_error),
                    rms_true_error: avg(&|m| m.rms_true_error),
                    peak_true_error: avg(&|m| m.peak_true_error),
                    peak_time: avg(&|m| m.peak_time),
                    peak_in_transition: ms.iter().all(|m| m.peak_in_transition),
                    ma: avg(&|m| m.ma),
                    msd: avg(&|m| m.msd),
                    settling_time: avg(&|m| m.settling_time),
                    rms_current: avg(&|m| m.rms_current),
                    peak_current: avg(&|m| m.peak_current),
                    chattering: avg(&|m| m.chattering),
                    saturation_duty: avg(&|m| m.saturation_duty),
                },
                peak_in_transition: ms.iter().filter(|m| m.peak_in_transition).count() as f64 / n,
            });
        }
    }
    rows
}

/// `results/table1_true_error.csv`: the measured error of Table 1 beside the stage's true
/// error (true position - reference), one row per gain set, controller and case, means over
/// the seeds [um]. The header once; `gains` names the set (paper, tuned).
pub fn true_error_csv(sets: &[(&str, Vec<Row>)]) -> String {
    let mut s = String::from(
        "gains,controller,case,rms_measured_um,rms_true_um,peak_measured_um,peak_true_um,runs\n",
    );
    for (gains, rows) in sets {
        for r in rows {
            let m = &r.mean;
            s.push_str(&format!(
                "{gains},{},{},{:.6},{:.6},{:.6},{:.6},{}\n",
                r.controller,
                r.case,
                m.rms_error * 1e6,
                m.rms_true_error * 1e6,
                m.peak_error * 1e6,
                m.peak_true_error * 1e6,
                r.runs
            ));
        }
    }
    s
}

/// `results/table1.csv`: one row per controller and case.
pub fn table_csv(rows: &[Row]) -> String {
    let mut s = String::from(
        "controller,case,rms_mean_um,rms_std_um,peak_um,ma_um,msd_um,current_rms_a,current_peak_a,settling_s,chattering_a,saturation_duty,runs\n",
    );
    for r in rows {
        let m = &r.mean;
        s.push_str(&format!(
            "{},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{}\n",
            r.controller,
            r.case,
            r.rms_mean * 1e6,
            r.rms_std * 1e6,
            m.peak_error * 1e6,
            m.ma * 1e6,
            m.msd * 1e6,
            m.rms_current,
            m.peak_current,
            m.settling_time,
            m.chattering,
            m.saturation_duty,
            r.runs
        ));
    }
    s
}

/// The three claims of `docs/model.md` §6.3, evaluated on `rows`: (claim, held, explanation).
pub fn claims(rows: &[Row]) -> Vec<(&'static str, bool, String)> {
    let get =
        |c: &str, case: u8| rows.iter().find(|r| r.controller == c && r.case == case).map(|r| r.rms_mean);
    let mut out = vec![];
    let mut c1 = true;
    let mut why = vec![];
    for case in [1u8, 2] {
        let (Some(pid), Some(smc), Some(fosta), Some(ann)) =
            (get("PID", case), get("SMC", case), get("FOSTA", case), get("ANN-FSA", case))
        else {
            continue;
        };
        let smallest = ann < pid && ann < smc && ann < fosta;
        let fosta_below = fosta < pid && fosta < smc;
        c1 &= smallest && fosta_below;
        why.push(format!(
            "Case {case}: ANN-FSA {} smallest, FOSTA {} below PID and SMC",
            if smallest { "is" } else { "is NOT" },
            if fosta_below { "is" } else { "is NOT" }
        ));
    }
    out.push(("1: ANN-FSA has the smallest RMS; FOSTA is below PID and SMC", c1, why.join("; ")));
    let diffs: Vec<(&str, f64, f64)> =
        CONTROLLERS.iter().filter_map(|(c, _)| Some((*c, get(c, 2)? - get(c, 1)?, get(c, 1)?))).collect();
    let small = diffs.iter().all(|(_, d, rms)| d.abs() <= 0.05 * rms);
    let ann_smallest = diffs
        .iter()
        .find(|(c, _, _)| *c == "ANN-FSA")
        .is_some_and(|(_, d, _)| diffs.iter().all(|(c, o, _)| *c == "ANN-FSA" || d.abs() <= o.abs()));
    out.push((
        "2: Case 2 - Case 1 is small (<= 5 % of RMS) and smallest in magnitude for ANN-FSA",
        small && ann_smallest,
        format!(
            "differences [um]: {}; all small: {}; ANN-FSA's smallest: {}",
            diffs.iter().map(|(c, d, _)| format!("{c} {:+.4}", d * 1e6)).collect::<Vec<_>>().join(", "),
            small,
            ann_smallest
        ),
    ));
    let all_transition = rows.iter().all(|r| r.peak_in_transition >= 0.5);
    let pid_peak =
        rows.iter().filter(|r| r.controller == "PID").map(|r| r.mean.peak_error).fold(0.0, f64::max);
    out.push((
        "3: the largest errors occur where the velocity changes; PID peaks at tens of um",
        all_transition && pid_peak >= 10e-6,
        format!(
            "peak in an acceleration phase (or <= 50 ms after) for every controller and case: {all_transition}; PID peak {:.1} um",
            pid_peak * 1e6
        ),
    ));
    out
}
