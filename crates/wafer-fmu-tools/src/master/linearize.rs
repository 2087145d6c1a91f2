//! Linearisation of a Model Exchange plant at an operating point: the matrices of
//!
//! ```text
//! dx/dt = A dx + B du,    dy = C dx + D du
//! A = df/dx,  B = df/du,  C = dg/dx,  D = dg/du
//! ```
//!
//! for the plant `x' = f(t, x, u)`, `y = g(t, x, u)` with `x` its continuous states in the
//! order of its state vector, `u` its continuous Real inputs and `y` its Real outputs, in
//! the order of the description, each in the FMU's own units. When the description declares
//! `providesDirectionalDerivative(s)="true"` for Model Exchange, column `j` of `[A; C]` and
//! `[B; D]` is one call of fmi2GetDirectionalDerivative / fmi3GetDirectionalDerivative
//! with the seed `e_j` (exact for an FMU whose partials are exact, as this project's
//! plant's); otherwise it is the central difference `(F(z + h e_j) - F(z - h e_j)) / 2h`
//! of the FMU's derivatives and outputs, `h = 1e-6 max(|z_j|, nominal_j)` (truncation
//! error `F''' h^2 / 6`, rounding `1e-16 |F| / h`), and the instance is set back to the
//! point afterwards.
//!
//! [`linearize`] loads a plant archive, initializes it and sets the operating point
//! (position `p0`, velocity `v0`, current `i0`, placed by the plant's [`PlantMap`]: the
//! state that is the mapped true position, the state that is its derivative, and the mapped
//! current input, each divided by its factor; a plant whose mapped position is an output
//! and no state is linearised at the states it starts from, at standstill only);
//! [`linearize_instance`] linearises an
//! instance a caller has already brought to its point in Continuous-Time Mode.

use super::{instantiate_plant, PlantMap};
use crate::description::{Kind, Start};
use crate::import::any::{AnyFmu, AnySlave};
use crate::import::description::{Description, Interface};
use crate::import::host::HostError;
use std::collections::BTreeMap;
use std::path::Path;

/// The operating point of a stage plant, in SI units (the plant map's factors convert
/// them to the FMU's variables).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OperatingPoint {
    /// Position p0 [m].
    pub position: f64,
    /// Velocity v0 [m/s].
    pub velocity: f64,
    /// Current i0 [A].
    pub current: f64,
}

/// How the matrices were obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// The FMU's directional derivatives.
    DirectionalDerivatives,
    /// Central differences of its derivatives and outputs (it provides no directional
    /// derivatives).
    CentralDifferences,
}

/// The linearised plant: `a` is states x states, `b` states x inputs, `c` outputs x states,
/// `d` outputs x inputs (row-major: `a[i][j] = d x'_i / d x_j`).
#[derive(Debug, Clone, PartialEq)]
pub struct Linearization {
    pub a: Vec<Vec<f64>>,
    pub b: Vec<Vec<f64>>,
    pub c: Vec<Vec<f64>>,
    pub d: Vec<Vec<f64>>,
    /// The names of the states, inputs and outputs, in the order of the rows and columns.
    pub states: Vec<String>,
    pub inputs: Vec<String>,
    pub outputs: Vec<String>,
    pub method: Method,
}

/// Loads the Model Exchange interface of the plant archive `plant`, sets the start values
/// `params`, initializes it at t = 0, sets the operating point `point` in Continuous-Time
/// Mode and linearises it there ([`linearize_instance`]).
pub fn linearize(
    plant: &Path,
    map: &PlantMap,
    params: &BTreeMap<String, Start>,
    point: &OperatingPoint,
) -> Result<Linearization, String> {
    let at = |e: String| format!("linearize {}: {e}", plant.display());
    let fmu = AnyFmu::open_as(plant, Interface::ModelExchange).map_err(at)?;
    let d = fmu.description();
    let Some(position) = map.position.as_ref() else {
        return Err(at(
            "the plant map names no true position (role position); a state is needed for p0".into()
        ));
    };
    let states = d.states().map_err(at)?;
    let index = |name: &str| states.iter().position(|(x, _)| x.name == name);
    // The position and velocity states; a plant whose position is an output, not a state,
    // is linearised at the states it starts from, which must then be the point (rest at 0).
    let placed = match index(&position.name) {
        Some(ip) => {
            let velocity = &states[ip].1.name;
            let iv = index(velocity).ok_or_else(|| {
                at(format!(
                    "the derivative of the position state {}, {velocity}, is not a continuous state; expected a second-order stage (position, velocity)",
                    position.name
                ))
            })?;
            Some((ip, iv))
        }
        None if point.position == 0.0 && point.velocity == 0.0 => None,
        None => {
            return Err(at(format!(
                "{} is not a continuous state of {} (its states: {}), so the point p0 = {} m, v0 = {} m/s cannot be set; \
                 such a plant is linearised at standstill at its start values only",
                position.name,
                d.model_name,
                states.iter().map(|(x, _)| x.name.as_str()).collect::<Vec<_>>().join(", "),
                point.position,
                point.velocity
            )))
        }
    };
    let run = || -> Result<Linearization, HostError> {
        let (mut s, _, input, input_f32) = instantiate_plant(&fmu, map, params, false)?;
        s.enter_initialization_mode(0.0, None)?;
        s.exit_initialization_mode()?;
        for _ in 0..1000 {
            if !s.update_discrete_states()?.discrete_states_need_update {
                break;
            }
        }
        s.enter_continuous_time_mode()?;
        s.set_time(0.0)?;
        let current = point.current * map.current.factor;
        if input_f32 {
            s.set_float32(&[input], &[current as f32])?;
        } else {
            s.set_real(&[input], &[current])?;
        }
        let mut x = vec![0.0; states.len()];
        s.get_continuous_states(&mut x)?;
        if let Some((ip, iv)) = placed {
            x[ip] = point.position / position.factor;
            x[iv] = point.velocity / position.factor;
            s.set_continuous_states(&x)?;
        }
        linearize_instance(&mut s, d)
    };
    run().map_err(|e| at(e.0))
}

/// The linearisation of the instance `s` of the plant described by `d` at its current time,
/// states and inputs; `s` is in Continuous-Time Mode (Model Exchange) and is left at the
/// same point.
pub fn linearize_instance(s: &mut AnySlave<'_>, d: &Description) -> Result<Linearization, HostError> {
    let states = d.states().map_err(HostError)?;
    let real = |v: &&crate::import::description::Variable, causality: &str| {
        v.kind == Some(Kind::Real) && v.causality == causality
    };
    let inputs: Vec<_> =
        d.variables.iter().filter(|v| real(v, "input") && v.variability == "continuous").collect();
    let outputs: Vec<_> = d.variables.iter().filter(|v| real(v, "output")).collect();
    let (nx, nu, ny) = (states.len(), inputs.len(), outputs.len());
    let known: Vec<u32> = states
        .iter()
        .map(|(x, _)| x.value_reference)
        .chain(inputs.iter().map(|u| u.value_reference))
        .collect();
    let unknown: Vec<u32> = states
        .iter()
        .map(|(_, dx)| dx.value_reference)
        .chain(outputs.iter().map(|y| y.value_reference))
        .collect();
    // columns[j]: d(unknowns) / d known_j.
    let mut columns = vec![vec![0.0; nx + ny]; nx + nu];
    let method = if d.provides_directional_derivatives(Interface::ModelExchange) {
        let mut seed = vec![0.0; nx + nu];
        for (j, column) in columns.iter_mut().enumerate() {
            seed.fill(0.0);
            seed[j] = 1.0;
            s.get_directional_derivative(&unknown, &known, &seed, column)?;
        }
        Method::DirectionalDerivatives
    } else {
        central_differences(s, nx, &known[nx..], &unknown[nx..], &mut columns)?;
        Method::CentralDifferences
    };
    let block = |rows: std::ops::Range<usize>, cols: std::ops::Range<usize>| -> Vec<Vec<f64>> {
        rows.map(|i| cols.clone().map(|j| columns[j][i]).collect()).collect()
    };
    Ok(Linearization {
        a: block(0..nx, 0..nx),
        b: block(0..nx, nx..nx + nu),
        c: block(nx..nx + ny, 0..nx),
        d: block(nx..nx + ny, nx..nx + nu),
        states: states.iter().map(|(x, _)| x.name.clone()).collect(),
        inputs: inputs.iter().map(|u| u.name.clone()).collect(),
        outputs: outputs.iter().map(|y| y.name.clone()).collect(),
        method,
    })
}

/// The state derivatives and the outputs `outputs` at the instance's point.
fn evaluate(s: &mut AnySlave<'_>, nx: usize, outputs: &[u32], out: &mut [f64]) -> Result<(), HostError> {
    let (dx, y) = out.split_at_mut(nx);
    s.get_derivatives(dx)?;
    s.get_real(outputs, y)
}

/// Central differences of the derivatives and outputs with respect to the states and the
/// inputs `inputs`; the instance is set back to the point.
fn central_differences(
    s: &mut AnySlave<'_>,
    nx: usize,
    inputs: &[u32],
    outputs: &[u32],
    columns: &mut [Vec<f64>],
) -> Result<(), HostError> {
    let mut x = vec![0.0; nx];
    let mut nominal = vec![1.0; nx];
    s.get_continuous_states(&mut x)?;
    s.get_nominals_of_continuous_states(&mut nominal)?;
    let mut u = vec![0.0; inputs.len()];
    s.get_real(inputs, &mut u)?;
    let n = nx + outputs.len();
    let (mut plus, mut minus) = (vec![0.0; n], vec![0.0; n]);
    for (j, column) in columns.iter_mut().enumerate() {
        let (z, scale) = if j < nx { (x[j], nominal[j]) } else { (u[j - nx], 1.0) };
        let h = 1e-6 * z.abs().max(scale);
        for (sign, out) in [(1.0, &mut plus), (-1.0, &mut minus)] {
            if j < nx {
                let mut xs = x.clone();
                xs[j] = z + sign * h;
                s.set_continuous_states(&xs)?;
            } else {
                s.set_real(&inputs[j - nx..=j - nx], &[z + sign * h])?;
            }
            evaluate(s, nx, outputs, out)?;
        }
        if j < nx {
            s.set_continuous_states(&x)?;
        } else {
            s.set_real(&inputs[j - nx..=j - nx], &[z])?;
        }
        for (c, (p, m)) in column.iter_mut().zip(plus.iter().zip(&minus)) {
            *c = (p - m) / (2.0 * h);
        }
    }
    Ok(())
}
