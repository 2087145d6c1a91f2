//! The loop with the controller driven by its clock (FMI 3.0): Co-Simulation with Event
//! Mode (`--controller-interface cs-events`) or Scheduled Execution (`se`), beside
//! Co-Simulation without clocks (`cs`, the loop of [`super::simulate_observed`]).
//!
//! The master asks the controller for its clock's timing (fmi3GetIntervalDecimal and
//! fmi3GetShiftDecimal in Initialization Mode: `T` and the shift `s`), and the loop's
//! points are the communication grid `t_n = n h` and the ticks `t_k = s + k T` merged (a
//! tick within `1e-9 T` of a grid point is that point): the ticks are events of the loop,
//! so every master step size samples the controller exactly at its ticks, and a Model
//! Exchange plant's integration stops there. At a tick the controller's inputs are set
//! from the outputs of the trajectory and the plant at that instant and its partition runs
//! (cs-events: fmi3EnterEventMode, fmi3SetClock, the inputs, fmi3UpdateDiscreteStates, the
//! outputs, fmi3EnterStepMode; se: the inputs, fmi3ActivateModelPartition, the outputs);
//! the plant receives the new current from then on. Between ticks the controller's outputs
//! hold (cs-events steps it from point to point; in se it has no steps). The trace records
//! the grid points.
//!
//! With `h = T` every point is a tick and the loop is the Co-Simulation loop bit for bit:
//! the controller's output at a tick is the command of the sample before (its one-sample
//! delay), which does not depend on the inputs set at the tick, so setting them first
//! changes nothing. With `h` a multiple of `T` it is the `h = T` loop recorded at every
//! `h / T`-th point. From grid point to grid point the step is `h`, from tick to tick `T`.

use super::{plant_of, plant_outputs, start, stop_time, LoopFmus, LoopSetup, Trace};
use crate::import::any::{AnyFmu, AnySlave};
use crate::import::host::HostError;
use crate::import::host3::{self, Clocked};

/// How the loop drives the controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ControllerInterface {
    /// Co-Simulation without Event Mode: the controller samples inside fmi3DoStep (FMI 2.0
    /// or 3.0).
    #[default]
    CoSimulation,
    /// FMI 3.0 Co-Simulation with Event Mode: a tick of the clock in Event Mode.
    CoSimulationEvents,
    /// FMI 3.0 Scheduled Execution: a model partition per tick.
    ScheduledExecution,
}

impl ControllerInterface {
    /// The three, with their names on the command line.
    pub const ALL: [(ControllerInterface, &'static str); 3] = [
        (ControllerInterface::CoSimulation, "cs"),
        (ControllerInterface::CoSimulationEvents, "cs-events"),
        (ControllerInterface::ScheduledExecution, "se"),
    ];

    /// Parses `cs`, `cs-events` or `se`.
    pub fn parse(text: &str) -> Result<Self, String> {
        let t = text.trim();
        Self::ALL.iter().find(|(_, n)| *n == t).map(|(i, _)| *i).ok_or_else(|| {
            format!(
                "--controller-interface {t}: expected cs (Co-Simulation), cs-events (FMI 3.0 Co-Simulation with Event Mode, \
                 the controller's clock ticked by the master) or se (FMI 3.0 Scheduled Execution)"
            )
        })
    }

    /// The name on the command line.
    pub fn name(self) -> &'static str {
        Self::ALL.iter().find(|(i, _)| *i == self).map_or("cs", |(_, n)| n)
    }
}

/// The controller instance of a clocked loop and what it needs each tick.
struct ClockedController<'a> {
    s: host3::Slave<'a>,
    interface: ControllerInterface,
    clock: u32,
    inputs: [u32; 4],
    output: [u32; 1],
}

impl<'a> ClockedController<'a> {
    /// Instantiates the FMI 3.0 controller for `interface`, with its start values set.
    fn new(fmus: &'a LoopFmus, setup: &LoopSetup) -> Result<Self, HostError> {
        let ct = &fmus.controller;
        let interface = setup.controller_interface;
        let AnyFmu::V3(fmu) = ct else {
            return Err(HostError(format!(
                "--controller-interface {}: the controller {} is an FMI 2.0 FMU, which has no clocks; \
                 export the FMI 3.0 one (wafer-fmu export --fmi-version 3) or use --controller-interface cs",
                interface.name(),
                ct.model_identifier()
            )));
        };
        let d = fmu.description();
        let clocks: Vec<_> = d.variables.iter().filter(|v| v.type_name == "Clock").collect();
        let (offered, what) = match interface {
            ControllerInterface::ScheduledExecution => {
                (d.scheduled_execution, "no <ScheduledExecution> element")
            }
            _ => (d.has_event_mode, "hasEventMode=\"false\""),
        };
        if !offered || clocks.len() != 1 {
            return Err(HostError(format!(
                "--controller-interface {}: the controller {} has {what} or not one clock ({} clocks); expected the FMI 3.0 \
                 controller with its clock sample",
                interface.name(),
                ct.model_identifier(),
                clocks.len()
            )));
        }
        let clocked = match interface {
            ControllerInterface::ScheduledExecution => Clocked::Scheduled,
            _ => Clocked::EventMode,
        };
        let mut s = fmu.instantiate_clocked("controller", false, clocked)?;
        for (k, v) in &setup.controller {
            s.set_by_name(k, *v)?;
        }
        let inputs = [
            ct.real("position_measured")?,
            ct.real("reference_position")?,
            ct.real("reference_velocity")?,
            ct.real("reference_acceleration")?,
        ];
        Ok(ClockedController {
            s,
            interface,
            clock: clocks[0].value_reference,
            inputs,
            output: [ct.real("current")?],
        })
    }

    /// The tick at `t` with the inputs `x`: the controller's output after it. `first`: the
    /// Event Mode that fmi3ExitInitializationMode entered.
    fn tick(&mut self, t: f64, x: &[f64; 4], first: bool) -> Result<f64, HostError> {
        let mut u = [0.0];
        match self.interface {
            ControllerInterface::ScheduledExecution => {
                self.s.set_float64(&self.inputs, x)?;
                self.s.activate_model_partition(self.clock, t)?;
            }
            _ => {
                if !first {
                    self.s.enter_event_mode_cs()?;
                }
                self.s.activate_clocks(&[self.clock])?;
                self.s.set_float64(&self.inputs, x)?;
                let d = self.s.update_discrete_states_cs()?;
                if d.terminate_simulation {
                    return Err(HostError(format!("at t = {t} s, the controller asked to terminate")));
                }
            }
        }
        self.s.get_float64(&self.output, &mut u)?;
        if self.interface == ControllerInterface::CoSimulationEvents {
            self.s.enter_step_mode()?;
        }
        Ok(u[0])
    }
}

/// The loop of [`super::simulate_observed`] with the controller driven by its clock
/// (module docs); `observe(n, steps)` is called at every grid point.
pub fn simulate(
    fmus: &LoopFmus,
    setup: &LoopSetup,
    observe: &mut dyn FnMut(u64, u64) -> Result<(), HostError>,
) -> Result<Trace, HostError> {
    let h = setup.step;
    let tr = &fmus.trajectory;
    let mut traj: AnySlave<'_> = start(tr, "trajectory", &setup.trajectory, false)?;
    let mut ctrl = ClockedController::new(fmus, setup)?;
    let map = &fmus.plant_map;
    let mut plant = plant_of(fmus, setup)?;
    let stop = stop_time(&mut traj, tr, setup)?;
    let steps = (stop / h).round() as u64;
    let end = steps as f64 * h;
    traj.enter_initialization_mode(0.0, Some(end))?;
    traj.exit_initialization_mode()?;
    ctrl.s.enter_initialization_mode(0.0, Some(end))?;
    let (interval, shift) = ctrl.s.clock_timing(ctrl.clock)?;
    if !(interval.is_finite() && interval > 0.0 && shift.is_finite() && shift >= 0.0) {
        return Err(HostError(format!(
            "the controller's clock has interval {interval} s and shift {shift} s; expected an interval > 0 and a shift >= 0"
        )));
    }
    ctrl.s.exit_initialization_mode()?;
    plant.initialize(end).map_err(|e| HostError(format!("at t = 0 s, plant: {e}")))?;
    let traj_out = [tr.real("position")?, tr.real("velocity")?, tr.real("acceleration")?];

    let mut trace = Trace::with_capacity(steps as usize + 1);
    let (mut r, mut y, mut u) = ([0.0; 3], [0.0; 2], 0.0);
    let at = |t: f64, who: &str, e: HostError| HostError(format!("at t = {t} s, {who}: {e}"));
    // Grid point n and tick k, both counted as integers.
    let (mut n, mut k) = (0u64, 0u64);
    let same = 1e-9 * interval;
    let mut first = true;
    // The next point after grid point n and tick k: (time, on the grid, a tick).
    let point = |n: u64, k: u64| {
        let grid = n as f64 * h;
        let tick = shift + k as f64 * interval;
        if (grid - tick).abs() <= same {
            (grid, true, true)
        } else if grid < tick {
            (grid, true, false)
        } else {
            (tick, false, true)
        }
    };
    loop {
        let (t, on_grid, on_tick) = point(n, k);
        if on_grid {
            observe(n, steps)?;
        }
        traj.get_real(&traj_out, &mut r)?;
        plant_outputs(plant.as_mut(), map, t, &mut y)?;
        if on_tick {
            u = ctrl.tick(t, &[y[0], r[0], r[1], r[2]], first).map_err(|e| at(t, "controller", e))?;
            first = false;
            k += 1;
        }
        if on_grid {
            trace.record(t, &r, &y, u);
            if n == steps {
                break;
            }
            n += 1;
        }
        // From grid point to grid point the step is h, as in the loop without clocks, and
        // from tick to tick T (t + h and the next point n h may differ in the last bit).
        let (next, next_on_grid, next_on_tick) = point(n, k);
        let dt = if on_grid && next_on_grid {
            h
        } else if on_tick && next_on_tick {
            interval
        } else {
            next - t
        };
        plant.set_input(t, u * map.current.factor).map_err(|e| at(t, "plant", e))?;
        traj.do_step(t, dt)?;
        if ctrl.interface == ControllerInterface::CoSimulationEvents {
            ctrl.s.do_step(t, dt).map_err(|e| at(t, "controller", e))?;
        }
        plant.advance(t, dt).map_err(|e| at(t, "plant", e))?;
    }
    traj.terminate()?;
    ctrl.s.terminate()?;
    plant.terminate()?;
    Ok(trace)
}
