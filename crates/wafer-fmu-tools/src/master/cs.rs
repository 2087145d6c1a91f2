//! A co-simulation plant in the loop: FMI 2.0 or FMI 3.0 Co-Simulation through
//! [`AnySlave`]. The FMU integrates itself: each communication interval
//! [t_n, t_n + h] is one doStep after the input was set at t_n.

use super::{instantiate_plant, Plant, PlantMap};
use crate::description::Start;
use crate::import::any::{AnyFmu, AnySlave};
use crate::import::host::HostError;
use std::collections::BTreeMap;

/// An instance of a Co-Simulation plant, with the value references of its roles.
pub struct CsPlant<'a> {
    s: AnySlave<'a>,
    /// position_measured, position (the measured one again when no true position is mapped).
    out: [u32; 2],
    input: u32,
    /// The input is an FMI 3.0 Float32 (set with fmi3SetFloat32).
    input_f32: bool,
}

impl<'a> CsPlant<'a> {
    /// Instantiates `fmu` (opened as Co-Simulation) and sets `params`.
    pub fn new(
        fmu: &'a AnyFmu,
        map: &PlantMap,
        params: &BTreeMap<String, Start>,
        logging: bool,
    ) -> Result<Self, HostError> {
        let (s, out, input, input_f32) = instantiate_plant(fmu, map, params, logging)?;
        Ok(CsPlant { s, out, input, input_f32 })
    }
}

impl Plant for CsPlant<'_> {
    fn initialize(&mut self, stop: f64) -> Result<(), HostError> {
        self.s.enter_initialization_mode(0.0, Some(stop))?;
        self.s.exit_initialization_mode()
    }

    fn outputs(&mut self, y: &mut [f64; 2]) -> Result<(), HostError> {
        self.s.get_real(&self.out, y)
    }

    fn set_input(&mut self, _t: f64, value: f64) -> Result<(), HostError> {
        if self.input_f32 {
            self.s.set_float32(&[self.input], &[value as f32])
        } else {
            self.s.set_real(&[self.input], &[value])
        }
    }

    fn advance(&mut self, t: f64, h: f64) -> Result<(), HostError> {
        self.s.do_step(t, h)
    }

    fn terminate(&mut self) -> Result<(), HostError> {
        self.s.terminate()
    }
}
