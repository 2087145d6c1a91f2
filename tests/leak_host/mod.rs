//! The C-API test host run under valgrind (`tests/memory.rs`) and by
//! `examples/leak_check.rs`: cycles of fmi2Instantiate, fmi2SetupExperiment,
//! initialization, 100 steps with varying inputs, fmi2GetFMUstate,
//! fmi2SerializedFMUstateSize + fmi2SerializeFMUstate, fmi2DeSerializeFMUstate,
//! fmi2SetFMUstate, fmi2FreeFMUstate of both states, fmi2Terminate, fmi2Reset and a short
//! second run, fmi2Terminate and fmi2FreeInstance, for each of the three models. The
//! controller takes the four algorithms in turn (PID, SMC, FOSTA, ANN-FSA), logging is on
//! every other cycle.
//!
//! Each cycle also makes the mistakes a host makes and that the FMU must survive without
//! touching freed memory: a refused fmi2Instantiate (foreign GUID), fmi2SetFMUstate and
//! fmi2FreeFMUstate through a copy of the pointer of a state freed before, and a second
//! fmi2FreeInstance of the freed instance.
//!
//! Used as a module by a crate that has `common` (tests/common) at its root.

#![allow(dead_code)]

use crate::common::*;
use std::ptr;

/// Steps per run.
pub const STEPS: usize = 100;

/// One cycle: the three models through their life cycle; returns the steps made.
pub fn cycle(api: &'static Api, k: usize) -> usize {
    let mut steps = 0;
    for model in Model::ALL {
        let args = Args { logging_on: k % 2 == 0, ..Args::new(model) };
        let i = instantiate_with(api, model, &args)
            .unwrap_or_else(|m| panic!("fmi2Instantiate({}) returned NULL: {}", model.id(), describe(&m)));
        if model == Model::Controller {
            let algorithm = (k % 4) as i32 + 1;
            i.ok(i.set_integer(&[ctrl::vr::ALGORITHM], &[algorithm]), "algorithm");
        }
        i.init(0.0, Some(STEPS as f64 * H + 1.0));
        let out = run_steps(&i, 0, STEPS);
        steps += out.len();

        // FMU state: get, serialize, deserialize, set, free.
        let mut s: fmi2FMUstate = ptr::null_mut();
        i.ok(i.get_state(&mut s), "fmi2GetFMUstate");
        let bytes = i.serialize(s);
        let mut d: fmi2FMUstate = ptr::null_mut();
        i.ok(i.deserialize(&bytes, &mut d), "fmi2DeSerializeFMUstate");
        i.ok(i.set_state(d), "fmi2SetFMUstate");
        assert_eq!(i.outputs_bits(), *out.last().unwrap(), "{}: restored outputs", model.id());
        let dangling = s;
        i.ok(i.free_state(&mut s), "fmi2FreeFMUstate");
        i.ok(i.free_state(&mut d), "fmi2FreeFMUstate (deserialized)");
        // A copy of the freed pointer: refused, nothing read or freed twice.
        assert_eq!(i.set_state(dangling), fmi2Error, "fmi2SetFMUstate of a freed state");
        let mut again = dangling;
        assert_eq!(i.free_state(&mut again), fmi2Error, "fmi2FreeFMUstate of a freed state");
        i.ok(i.terminate(), "fmi2Terminate");

        // Reset and a short second run.
        i.ok(i.reset(), "fmi2Reset");
        i.init(0.0, None);
        steps += run_steps(&i, 0, 10).len();
        i.ok(i.terminate(), "fmi2Terminate after the reset");

        // Free, then free the same pointer again (a no-op).
        let c = i.c;
        drop(i);
        // SAFETY: the FMU must recognise a pointer it freed already and leave it alone.
        unsafe { (api.FreeInstance)(c) };

        // A refused instantiation allocates nothing that stays.
        let foreign =
            Args { guid: Some("{1AE5E10D-9521-4DE3-80B9-D0EAAA7D5AF1}".into()), ..Args::new(model) };
        assert!(instantiate_with(api, model, &foreign).is_err(), "a foreign GUID was accepted");
    }
    steps
}

/// `cycles` cycles; returns the steps made.
pub fn run(api: &'static Api, cycles: usize) -> usize {
    (0..cycles).map(|k| cycle(api, k)).sum()
}
