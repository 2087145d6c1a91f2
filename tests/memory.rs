//! The C-API test host under valgrind's memcheck: the host of `tests/leak_host` runs 1,000
//! cycles of instantiate / setup / initialize / 100 steps / get + serialize + deserialize +
//! set + free FMU states / terminate / reset / free across the three models, with the
//! misuse a host makes (a second fmi2FreeInstance, a freed state's pointer used again, a
//! refused instantiation). There must be no memcheck error (invalid read or write, use of
//! uninitialised memory, invalid free) and no definitely or indirectly lost byte; Rust's
//! std may keep "still reachable" blocks.
//!
//! Self-contained: `the_c_api_host_runs_clean_under_valgrind` runs this test binary itself
//! under valgrind, restricted to `c_api_host_cycles` with `WAFER_FMU_HOST_CYCLES=1000` (run
//! natively, that test makes a few cycles). Without valgrind the valgrind test is skipped
//! with a notice, except under CI (`CI=true`), where it fails: `.ci/run` installs valgrind.

mod common;
mod leak_host;
mod memcheck;

use std::time::Instant;

/// Cycles of the valgrind run (each cycle: the three models).
const CYCLES: usize = 1000;
/// Cycles of the native run.
const NATIVE_CYCLES: usize = 20;

#[test]
fn c_api_host_cycles() {
    let cycles = std::env::var("WAFER_FMU_HOST_CYCLES")
        .ok()
        .map(|v| v.parse().expect("WAFER_FMU_HOST_CYCLES is a number"))
        .unwrap_or(NATIVE_CYCLES);
    let started = Instant::now();
    let steps = leak_host::run(common::api(), cycles);
    println!(
        "leak_host: {cycles} cycles, {} instances, {steps} steps in {:.1} s",
        cycles * common::Model::ALL.len(),
        started.elapsed().as_secs_f64()
    );
    assert_eq!(steps, cycles * common::Model::ALL.len() * (leak_host::STEPS + 10));
}

#[test]
fn the_c_api_host_runs_clean_under_valgrind() {
    memcheck::run_clean("c_api_host_cycles", "WAFER_FMU_HOST_CYCLES", "leak_host", CYCLES);
}
