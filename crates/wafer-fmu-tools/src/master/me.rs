//! A Model Exchange plant in the loop, integrated by the master (FMI 2.0 section 3.2.3;
//! FMI 3.0 section 3.2): the FMU gives dx/dt = f(t, x, u) and event indicators z(t, x, u);
//! a [`Solver`] (error-controlled, stiff-capable) integrates x, and the master handles the
//! FMU's events:
//!
//! * after initialization, the event iteration (newDiscreteStates / updateDiscreteStates
//!   until no further update is needed), then Continuous-Time Mode;
//! * at every communication point t_n where the input changes (the controller's current
//!   is piecewise constant, a discontinuity): Event Mode, the input set, the iteration,
//!   back to Continuous-Time Mode; an event that ended the interval at t_n (a time event
//!   there) leaves the FMU in its Event Mode, where the outputs are read and the input is
//!   set, so that t_n costs one event, not two;
//! * over [t_n, t_n+1]: integration to min(t_n+1, nextEventTime), stopping exactly at the
//!   next time event; each accepted solver step is followed by setTime, setContinuousStates
//!   and (when the FMU needs it) completedIntegratorStep, whose enterEventMode is a step
//!   event; a sign change of an event indicator is a state event at its root, located by
//!   the solver;
//! * after every event the solver restarts from the FMU's states (and nominals), keeping
//!   its step size (and, for Radau IIA, its Jacobian: from the FMU's directional
//!   derivatives when it provides them, else from differences of its derivatives);
//! * terminateSimulation, from an event iteration or completedIntegratorStep, ends the run
//!   with the FMU's messages.
//!
//! A time event within 1e-9 h of a communication point is taken at its own instant, and the
//! interval counts as complete there (the FMU's event clock and the master's t_n = n h may
//! differ in their last bits).

use super::solver::{self, Reached, Solver, System, Tolerances};
use super::{instantiate_plant, Plant, PlantMap};
use crate::description::Start;
use crate::import::any::{AnyFmu, AnySlave};
use crate::import::description::Interface;
use crate::import::host::HostError;
use std::collections::BTreeMap;

/// At most this many event iterations, or events at one instant, before the run stops.
const MAX_ITERATIONS: usize = 1000;

/// An instance of a Model Exchange plant and its integrator.
pub struct MePlant<'a> {
    s: AnySlave<'a>,
    id: String,
    tolerances: Tolerances,
    solver: Option<Box<dyn Solver>>,
    /// The states (one dummy state with derivative 0 when the FMU has none).
    x: Vec<f64>,
    nominal: Vec<f64>,
    /// The FMU's own number of states.
    nx: usize,
    needs_completed_step: bool,
    time: f64,
    next_event: Option<f64>,
    nominals_changed: bool,
    out: [u32; 2],
    input: u32,
    input_f32: bool,
    last_input: Option<u64>,
    /// The Jacobian through the FMU's directional derivatives, when it provides them.
    jacobian: Option<Directional>,
    point: Point,
    /// After an event at the end of an interval the instance stays in Event Mode: the
    /// outputs are read there and the next input is set in the same Event Mode, one event
    /// per communication point rather than one for the time event and one for the input.
    in_event_mode: bool,
}

/// What the FMU's directional derivatives need for df/dx: the states' and the
/// derivatives' value references, and a seed and a column to compute in.
struct Directional {
    states: Vec<u32>,
    derivatives: Vec<u32>,
    seed: Vec<f64>,
    column: Vec<f64>,
}

/// The time and states last set on the FMU in Continuous-Time Mode (forgotten at every
/// event, where the FMU may change them; no states: none set): setting the same again is
/// skipped.
#[derive(Default)]
struct Point {
    t: Option<u64>,
    /// The states set, when `x_set`.
    x: Vec<f64>,
    x_set: bool,
}

impl Point {
    fn forget(&mut self) {
        self.t = None;
        self.x_set = false;
    }

    /// Sets t and x on the FMU, each unless it is what was set last.
    fn set(&mut self, s: &mut AnySlave<'_>, t: f64, x: &[f64]) -> Result<(), HostError> {
        if self.t != Some(t.to_bits()) {
            self.t = None;
            s.set_time(t)?;
            self.t = Some(t.to_bits());
        }
        if x.is_empty()
            || (self.x_set
                && self.x.len() == x.len()
                && self.x.iter().zip(x).all(|(a, b)| a.to_bits() == b.to_bits()))
        {
            return Ok(());
        }
        self.x_set = false;
        s.set_continuous_states(x)?;
        if self.x.len() != x.len() {
            self.x.resize(x.len(), 0.0);
        }
        for (a, &b) in self.x.iter_mut().zip(x) {
            *a = b;
        }
        self.x_set = true;
        Ok(())
    }
}

/// The FMU's continuous part as the solver sees it.
struct Continuous<'s, 'a> {
    s: &'s mut AnySlave<'a>,
    nx: usize,
    jacobian: Option<&'s mut Directional>,
    point: &'s mut Point,
}

impl Continuous<'_, '_> {
    fn at(&mut self, t: f64, x: &[f64]) -> Result<(), HostError> {
        self.point.set(self.s, t, &x[..self.nx])
    }
}

impl System for Continuous<'_, '_> {
    fn derivatives(&mut self, t: f64, x: &[f64], dx: &mut [f64]) -> Result<(), HostError> {
        self.at(t, x)?;
        if self.nx > 0 {
            self.s.get_derivatives(dx)
        } else {
            dx.fill(0.0);
            Ok(())
        }
    }

    fn indicators(&mut self, t: f64, x: &[f64], z: &mut [f64]) -> Result<(), HostError> {
        self.at(t, x)?;
        self.s.get_event_indicators(z)
    }

    /// df/dx column by column: `J e_j` from fmi2/fmi3GetDirectionalDerivative.
    fn jacobian(&mut self, t: f64, x: &[f64], jac: &mut [f64]) -> Result<bool, HostError> {
        let n = self.nx;
        let Some(d) = self.jacobian.as_deref_mut().filter(|d| d.states.len() == n) else { return Ok(false) };
        self.point.set(self.s, t, &x[..n])?;
        for j in 0..n {
            d.seed.fill(0.0);
            d.seed[j] = 1.0;
            self.s.get_directional_derivative(&d.derivatives, &d.states, &d.seed, &mut d.column)?;
            for i in 0..n {
                jac[i * n + j] = d.column[i];
            }
        }
        Ok(true)
    }
}

impl<'a> MePlant<'a> {
    /// Instantiates `fmu` (opened as Model Exchange) and sets `params`.
    pub fn new(
        fmu: &'a AnyFmu,
        map: &PlantMap,
        params: &BTreeMap<String, Start>,
        logging: bool,
        tolerances: Tolerances,
    ) -> Result<Self, HostError> {
        let (s, out, input, input_f32) = instantiate_plant(fmu, map, params, logging)?;
        let d = fmu.description();
        let jacobian = match d.states() {
            Ok(states) if d.provides_directional_derivatives(Interface::ModelExchange) => Some(Directional {
                states: states.iter().map(|(x, _)| x.value_reference).collect(),
                derivatives: states.iter().map(|(_, dx)| dx.value_reference).collect(),
                seed: vec![0.0; states.len()],
                column: vec![0.0; states.len()],
            }),
            _ => None,
        };
        Ok(MePlant {
            s,
            id: fmu.model_identifier().to_string(),
            tolerances,
            solver: None,
            x: Vec::new(),
            nominal: Vec::new(),
            nx: 0,
            needs_completed_step: fmu.description().needs_completed_integrator_step,
            time: 0.0,
            next_event: None,
            nominals_changed: true,
            out,
            input,
            input_f32,
            last_input: None,
            jacobian,
            point: Point::default(),
            in_event_mode: false,
        })
    }

    fn terminated(&self, call: &str) -> HostError {
        HostError(format!(
            "{}: {call} set terminateSimulation at t = {} s: {}",
            self.id,
            self.time,
            self.s.log_text()
        ))
    }

    /// The event iteration: updates the discrete states until the FMU needs no more.
    fn iterate(&mut self) -> Result<(), HostError> {
        for _ in 0..MAX_ITERATIONS {
            let d = self.s.update_discrete_states()?;
            if d.terminate_simulation {
                return Err(self.terminated("the event iteration"));
            }
            self.nominals_changed |= d.nominals_changed;
            self.next_event = d.next_event_time;
            if !d.discrete_states_need_update {
                return Ok(());
            }
        }
        Err(HostError(format!(
            "{}: the event iteration at t = {} s did not end after {MAX_ITERATIONS} updates",
            self.id, self.time
        )))
    }

    /// Restarts the solver from the FMU's states after an event (or the initialization).
    fn restart(&mut self) -> Result<(), HostError> {
        if self.nx > 0 {
            self.s.get_continuous_states(&mut self.x)?;
            if self.nominals_changed {
                self.s.get_nominals_of_continuous_states(&mut self.nominal)?;
                self.nominals_changed = false;
            }
        }
        match self.solver.as_mut() {
            Some(s) => s.reset(self.time, &self.x, &self.nominal),
            None => Err(HostError(format!("{}: the plant was not initialized", self.id))),
        }
    }

    /// Event Mode, unless the instance is in it (after an event that ended the interval).
    fn enter_event_mode(&mut self) -> Result<(), HostError> {
        if !self.in_event_mode {
            self.point.forget();
            self.s.enter_event_mode()?;
            self.in_event_mode = true;
        }
        Ok(())
    }

    /// Back to Continuous-Time Mode, the solver restarted, if in Event Mode.
    fn leave_event(&mut self) -> Result<(), HostError> {
        if !self.in_event_mode {
            return Ok(());
        }
        self.s.enter_continuous_time_mode()?;
        self.in_event_mode = false;
        self.restart()
    }

    /// One solver step towards `stop`; the FMU is left at the time and states reached.
    fn step(&mut self, stop: f64) -> Result<Reached, HostError> {
        let solver =
            self.solver.as_mut().ok_or_else(|| HostError(format!("{}: not initialized", self.id)))?;
        let mut system = Continuous {
            s: &mut self.s,
            nx: self.nx,
            jacobian: self.jacobian.as_mut(),
            point: &mut self.point,
        };
        let r = solver.step(&mut system, stop, &mut self.x)?;
        self.time = r.t;
        system.at(r.t, &self.x)?;
        Ok(r)
    }
}

impl Plant for MePlant<'_> {
    fn initialize(&mut self, stop: f64) -> Result<(), HostError> {
        self.s.enter_initialization_mode(0.0, Some(stop))?;
        self.s.exit_initialization_mode()?;
        // Now in Event Mode (FMI 2.0 and 3.0 Model Exchange).
        self.iterate()?;
        self.s.enter_continuous_time_mode()?;
        let (nx, nz) = self.s.me_sizes()?;
        self.nx = nx;
        self.x = vec![0.0; nx.max(1)];
        self.nominal = vec![1.0; nx.max(1)];
        self.solver = Some(solver::default_solver(nx.max(1), nz, self.tolerances)?);
        self.restart()
    }

    fn outputs(&mut self, y: &mut [f64; 2]) -> Result<(), HostError> {
        self.s.get_real(&self.out, y)
    }

    fn set_input(&mut self, _t: f64, value: f64) -> Result<(), HostError> {
        if self.last_input == Some(value.to_bits()) {
            return self.leave_event();
        }
        // The input jumps at this communication point: an event (in the Event Mode of one
        // that ended the interval, if any).
        self.enter_event_mode()?;
        if self.input_f32 {
            self.s.set_float32(&[self.input], &[value as f32])?;
        } else {
            self.s.set_real(&[self.input], &[value])?;
        }
        self.last_input = Some(value.to_bits());
        self.iterate()?;
        self.leave_event()
    }

    fn advance(&mut self, t: f64, h: f64) -> Result<(), HostError> {
        self.leave_event()?;
        let end = t + h;
        let close = 1e-9 * h;
        let mut events_here = 0usize;
        while end - self.time > close {
            let (target, timed) = match self.next_event {
                Some(te) if te <= end + close => (te.max(self.time), true),
                _ => (end, false),
            };
            let mut event = timed && target <= self.time;
            while self.time < target {
                let r = self.step(target)?;
                if self.needs_completed_step {
                    let (enter, stop) = self.s.completed_integrator_step()?;
                    if stop {
                        return Err(self.terminated("completedIntegratorStep"));
                    }
                    event |= enter;
                }
                if r.root || event {
                    event = true;
                    break;
                }
                event = timed && self.time >= target;
            }
            if event {
                events_here += 1;
                if events_here > MAX_ITERATIONS {
                    return Err(HostError(format!(
                        "{}: more than {MAX_ITERATIONS} events in the interval at t = {} s",
                        self.id, self.time
                    )));
                }
                self.enter_event_mode()?;
                self.iterate()?;
                if end - self.time > close {
                    self.leave_event()?;
                }
            }
        }
        Ok(())
    }

    fn terminate(&mut self) -> Result<(), HostError> {
        self.s.terminate()
    }
}
