//! The C-API test host of `tests/common` as a program, for valgrind's memcheck.
//!
//! It loads the built cdylib with `dlopen` (the path given as the second argument, else
//! `target/<profile>/libwafer_fmu.so` or `target/<profile>/deps/libwafer_fmu.so` beside this
//! example's folder) and runs `cycles` cycles (the first argument, default 1,000). Each cycle goes through
//! all three models: fmi2Instantiate, fmi2SetupExperiment, initialization, 100 steps with
//! varying inputs, fmi2GetFMUstate, fmi2SerializedFMUstateSize + fmi2SerializeFMUstate,
//! fmi2DeSerializeFMUstate, fmi2SetFMUstate, fmi2FreeFMUstate of both states, fmi2Terminate,
//! fmi2Reset and a short second run, fmi2Terminate, fmi2FreeInstance. The controller takes
//! the four algorithms in turn (PID, SMC, FOSTA, ANN-FSA), logging is on every other cycle.
//!
//! Each cycle also makes the mistakes a host makes and that the FMU must survive without
//! touching freed memory: a refused fmi2Instantiate (foreign GUID), fmi2SetFMUstate and
//! fmi2FreeFMUstate through a copy of the pointer of a state freed before, and a second
//! fmi2FreeInstance of the freed instance.
//!
//! ```sh
//! cargo build --release --example leak_check
//! valgrind --tool=memcheck --leak-check=full --errors-for-leak-kinds=definite \
//!     --error-exitcode=1 target/release/examples/leak_check 1000 [path/to/libwafer_fmu.so]
//! ```
//!
//! `tests/memory.rs` runs exactly that. Exit code 0 when every call returned what it must.

#[path = "../tests/common/mod.rs"]
mod common;

use common::*;
use std::path::PathBuf;
use std::ptr;
use std::sync::OnceLock;
use std::time::Instant;

/// Steps per run.
const STEPS: usize = 100;

/// The library: the given path, else the cdylib cargo built beside this example.
fn library(arg: Option<String>) -> PathBuf {
    if let Some(p) = arg {
        return PathBuf::from(p);
    }
    let exe = std::env::current_exe().expect("current_exe");
    let profile = exe.parent().and_then(|examples| examples.parent()).expect("target/<profile>/examples");
    let name = if cfg!(windows) { "wafer_fmu.dll" } else { "libwafer_fmu.so" };
    [profile.join(name), profile.join("deps").join(name)]
        .into_iter()
        .find(|p| p.is_file())
        .unwrap_or_else(|| panic!("no {name} in {} or its deps/: build the library first", profile.display()))
}

fn cycle(api: &'static Api, k: usize) -> usize {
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

fn main() {
    let mut args = std::env::args().skip(1);
    let cycles: usize = match args.next() {
        None => 1000,
        Some(a) => a.parse().unwrap_or_else(|_| panic!("usage: leak_check [cycles [library]], got {a:?}")),
    };
    // In a static, so that the library stays loaded and reachable until the process ends.
    static API: OnceLock<Api> = OnceLock::new();
    let api = API.get_or_init(|| Api::load(&library(args.next())));
    let started = Instant::now();
    let mut steps = 0;
    for k in 0..cycles {
        steps += cycle(api, k);
    }
    println!(
        "leak_check: {cycles} cycles, {} instances, {steps} steps in {:.1} s; library {}",
        cycles * Model::ALL.len(),
        started.elapsed().as_secs_f64(),
        api.path.display()
    );
}
