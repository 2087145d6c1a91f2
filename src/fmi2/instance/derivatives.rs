//! Partial derivatives of the instance (FMI 2.0 section 2.1.9, FMI 3.0 section 2.2.11):
//! `fmi2GetDirectionalDerivative` and `fmi3GetDirectionalDerivative` give
//! `sensitivity = J seed`, `fmi3GetAdjointDerivative` gives `sensitivity = J^T seed`, for a
//! model whose description declares them (`ModelMeta::directional_derivatives`), from its
//! exact partials ([`Model::partial_derivative`]). `J` is the Jacobian of the unknowns
//! `h` in `unknowns = h(knowns, rest)` of the current state, as the standard defines them:
//!
//! | state | unknowns | knowns |
//! | --- | --- | --- |
//! | Initialization Mode | the InitialUnknowns | the inputs, the time (FMI 3.0) |
//! | Event and Continuous-Time Mode (Model Exchange) | the outputs, the state derivatives | the continuous states, the inputs, the time (FMI 3.0) |
//! | Step Mode (Co-Simulation) | the outputs, the state derivatives | the inputs, the time (FMI 3.0) |
//!
//! and in Terminated (and FMI 2.0's StepFailed and Error) as in the state before, at the
//! last time and states. The discrete states (the sensor's held sample) are part of the
//! `rest`: held. In Initialization Mode the InitialUnknowns also depend on the parameters;
//! their partial derivatives with respect to parameters are not provided (refused with a
//! message naming the parameter). Every value reference is checked before anything is
//! computed, so a refused call writes nothing; a call allocates nothing (the unknowns and
//! knowns are resolved through the same tables as fmi2GetReal and fmi3GetFloat64, once to
//! check and once to compute).

use super::{CallResult, FsmState, Instance, Refusal};
use crate::description::{Causality, Fmi3Ref, FmiVersion, Kind, VarMeta, VarType};
use crate::fmi2::model::{Model, Wrt};
use std::fmt;

/// The partial-derivative calls of an instance, used by `api.rs` and `crate::fmi3::api`.
pub trait Derivatives {
    /// `sensitivity[i] = sum_j dh(unknowns[i]) / d knowns[j] * seed[j]`; value references of
    /// the instance's FMI version. The callers have checked the lengths (`seed` as long as
    /// `knowns`, `sensitivity` as long as `unknowns`).
    fn directional_derivative(
        &mut self,
        function: &str,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
    ) -> CallResult;

    /// `sensitivity[j] = sum_i dh(unknowns[i]) / d knowns[j] * seed[i]` (FMI 3.0: `seed` as
    /// long as `unknowns`, `sensitivity` as long as `knowns`).
    fn adjoint_derivative(
        &mut self,
        function: &str,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
    ) -> CallResult;
}

/// The two arrays of value references of the derivative functions.
#[derive(Debug, Clone, Copy)]
enum Arg {
    Unknowns,
    Knowns,
}

/// Element `.2` of an argument, as messages name it: `unknowns[2]` (FMI 3.0) or
/// `vUnknown_ref[2]` (FMI 2.0); formatted only when a message is written.
#[derive(Debug, Clone, Copy)]
struct Element(Arg, FmiVersion, usize);

impl fmt::Display for Element {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = match (self.0, self.1) {
            (Arg::Unknowns, FmiVersion::V2) => "vUnknown_ref",
            (Arg::Knowns, FmiVersion::V2) => "vKnown_ref",
            (Arg::Unknowns, FmiVersion::V3) => "unknowns",
            (Arg::Knowns, FmiVersion::V3) => "knowns",
        };
        write!(f, "{name}[{}]", self.2)
    }
}

/// The mode whose equations the Jacobian is of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Equations {
    Initialization,
    ModelExchange,
    CoSimulation,
}

impl<M: Model> Instance<M> {
    fn equations(&self) -> Equations {
        if self.s.fsm == FsmState::InitializationMode {
            Equations::Initialization
        } else if self.model_exchange {
            Equations::ModelExchange
        } else {
            Equations::CoSimulation
        }
    }

    /// Refuses the call when the model does not provide partial derivatives.
    fn check_provided(&self, function: &str, adjoint: bool) -> Result<(), Refusal> {
        if Self::meta_of().directional_derivatives {
            return Ok(());
        }
        let attribute = match (self.version, adjoint) {
            (FmiVersion::V2, _) => "providesDirectionalDerivative",
            (FmiVersion::V3, false) => "providesDirectionalDerivatives",
            (FmiVersion::V3, true) => "providesAdjointDerivatives",
        };
        Err(Refusal::error(format!("{function} is not provided by this FMU ({attribute}=\"false\")")))
    }

    /// The variable (declaration index and metadata) or the time (None) behind the value
    /// reference `r` of the instance's version, element `index` of the argument `arg`;
    /// partial derivatives are of Real (Float64) variables.
    fn derivative_ref(
        &self,
        function: &str,
        arg: Arg,
        index: usize,
        r: u32,
    ) -> Result<Option<(usize, &'static VarMeta)>, Refusal> {
        let what = Element(arg, self.version, index);
        let meta = Self::meta_of();
        let v = match self.version {
            FmiVersion::V2 => self.lookup(function, Kind::Real, r)?,
            FmiVersion::V3 => match meta.lookup_fmi3(r) {
                Some(Fmi3Ref::Time) => return Ok(None),
                Some(Fmi3Ref::Var(v)) if v.ty == VarType::Real => v,
                Some(Fmi3Ref::Clock(_, c)) => {
                    return Err(Refusal::error(format!(
                        "{function}: {what} = {r} is the clock {}; partial derivatives are of Float64 variables",
                        c.name
                    )))
                }
                Some(Fmi3Ref::Var(v)) => {
                    return Err(Refusal::error(format!(
                        "{function}: {what} = {r} is {}, a{} {} variable; partial derivatives are of Float64 variables",
                        v.name,
                        if v.ty == VarType::Enumeration { "n" } else { "" },
                        v.fmi3_type()
                    )))
                }
                None => {
                    return Err(Refusal::error(format!(
                        "{function}: {what} = {r} is an unknown value reference; {} has value references {}",
                        meta.model_identifier,
                        Self::fmi3_ranges()
                    )))
                }
            },
        };
        Ok(Some((meta.reals[v.vr as usize], v)))
    }

    /// The words for the unknowns and knowns of the current equations.
    fn jacobian_sets(&self) -> (&'static str, &'static str) {
        let knowns = match (self.equations(), self.version) {
            (Equations::Initialization, FmiVersion::V2) => "the inputs",
            (Equations::Initialization, FmiVersion::V3) => "the inputs and time (value reference 0)",
            (Equations::ModelExchange, FmiVersion::V2) => "the continuous states and the inputs",
            (Equations::ModelExchange, FmiVersion::V3) => {
                "the continuous states, the inputs and time (value reference 0)"
            }
            (Equations::CoSimulation, FmiVersion::V2) => "the inputs",
            (Equations::CoSimulation, FmiVersion::V3) => "the inputs and time (value reference 0)",
        };
        let unknowns = match self.equations() {
            Equations::Initialization => "the InitialUnknowns of the ModelStructure",
            _ => "the outputs and the state derivatives",
        };
        (unknowns, knowns)
    }

    /// The FMI 2.0 value reference of the unknown `unknowns[index] = r`.
    fn unknown(&self, function: &str, index: usize, r: u32) -> Result<u32, Refusal> {
        let what = Element(Arg::Unknowns, self.version, index);
        let meta = Self::meta_of();
        let state = self.s.fsm.name(self.version);
        let (unknowns, _) = self.jacobian_sets();
        let Some((i, v)) = self.derivative_ref(function, Arg::Unknowns, index, r)? else {
            return Err(Refusal::error(format!(
                "{function}: {what} = {r} is time, the independent variable, a known; in {state} the unknowns are {unknowns}"
            )));
        };
        let ok = match self.equations() {
            Equations::Initialization => meta.is_initial_unknown_at(i),
            _ => v.causality == Causality::Output || meta.is_derivative(i),
        };
        if !ok {
            return Err(Refusal::error(format!(
                "{function}: {what} = {r} is {}, a{} {} variable, not an unknown; in {state} the unknowns are {unknowns}",
                v.name,
                if matches!(v.causality, Causality::Input | Causality::Independent) { "n" } else { "" },
                v.causality.name()
            )));
        }
        Ok(v.vr)
    }

    /// The known `knowns[index] = r`.
    fn known(&self, function: &str, index: usize, r: u32) -> Result<Wrt, Refusal> {
        let what = Element(Arg::Knowns, self.version, index);
        let meta = Self::meta_of();
        let state = self.s.fsm.name(self.version);
        let (_, knowns) = self.jacobian_sets();
        let Some((i, v)) = self.derivative_ref(function, Arg::Knowns, index, r)? else {
            return Ok(Wrt::Time);
        };
        let ok = match self.equations() {
            Equations::Initialization => v.causality == Causality::Input,
            Equations::ModelExchange => v.causality == Causality::Input || meta.is_state(i),
            Equations::CoSimulation => v.causality == Causality::Input,
        };
        if ok {
            return Ok(Wrt::Real(v.vr));
        }
        if self.equations() == Equations::Initialization && v.causality == Causality::Parameter {
            return Err(Refusal::error(format!(
                "{function}: {what} = {r} is the parameter {}; partial derivatives with respect to parameters are not provided (in {state} the knowns are {knowns})",
                v.name
            )));
        }
        let what_it_is = if meta.is_state(i) {
            "a continuous state, a known in Model Exchange only".to_string()
        } else {
            format!(
                "a{} {} variable",
                if matches!(v.causality, Causality::Input | Causality::Output) { "n" } else { "" },
                v.causality.name()
            )
        };
        Err(Refusal::error(format!(
            "{function}: {what} = {r} is {}, {what_it_is}, not a known; in {state} the knowns are {knowns}",
            v.name
        )))
    }

    /// Checks every reference and that the model is there (computing it in
    /// Initialization Mode).
    fn check_jacobian_call(
        &mut self,
        function: &str,
        adjoint: bool,
        unknowns: &[u32],
        knowns: &[u32],
    ) -> Result<(), Refusal> {
        self.check_provided(function, adjoint)?;
        self.refresh(function)?;
        for (index, &r) in unknowns.iter().enumerate() {
            self.unknown(function, index, r)?;
        }
        for (index, &r) in knowns.iter().enumerate() {
            self.known(function, index, r)?;
        }
        if self.s.model.is_none() {
            return Err(Refusal::error(format!("{function}: the model is not initialized")));
        }
        Ok(())
    }

    /// `d unknowns[i] / d knowns[j]` (both checked).
    fn partial(
        &mut self,
        function: &str,
        unknowns: &[u32],
        i: usize,
        knowns: &[u32],
        j: usize,
    ) -> Result<f64, Refusal> {
        let u = self.unknown(function, i, unknowns[i])?;
        let k = self.known(function, j, knowns[j])?;
        let Some(model) = self.s.model.as_mut() else {
            return Err(Refusal::error(format!("{function}: the model is not initialized")));
        };
        model.partial_derivative(&self.s.vars, u, k).map_err(|e| Refusal::error(format!("{function}: {e}")))
    }
}

impl<M: Model> Instance<M> {
    /// `sensitivity = J seed` (`adjoint`: `J^T seed`), J the partial derivatives of the
    /// `unknowns` with respect to the `knowns`, after the call's checks.
    fn jacobian_product(
        &mut self,
        function: &str,
        adjoint: bool,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
    ) -> CallResult {
        self.check_jacobian_call(function, adjoint, unknowns, knowns)?;
        for (r, out) in sensitivity.iter_mut().enumerate() {
            let mut s = 0.0;
            for (c, &d) in seed.iter().enumerate() {
                if d != 0.0 {
                    let (i, j) = if adjoint { (c, r) } else { (r, c) };
                    s += self.partial(function, unknowns, i, knowns, j)? * d;
                }
            }
            *out = s;
        }
        Ok(false)
    }
}

impl<M: Model> Derivatives for Instance<M> {
    fn directional_derivative(
        &mut self,
        function: &str,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
    ) -> CallResult {
        self.jacobian_product(function, false, unknowns, knowns, seed, sensitivity)
    }

    fn adjoint_derivative(
        &mut self,
        function: &str,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
    ) -> CallResult {
        self.jacobian_product(function, true, unknowns, knowns, seed, sensitivity)
    }
}
