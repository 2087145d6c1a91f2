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

use std::process::Command;
use std::time::Instant;

/// Cycles of the valgrind run (each cycle: the three models).
const CYCLES: usize = 1000;
/// Cycles of the native run.
const NATIVE_CYCLES: usize = 20;

fn under_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

fn valgrind_installed() -> bool {
    Command::new("valgrind").arg("--version").output().is_ok_and(|o| o.status.success())
}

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
    if !valgrind_installed() {
        assert!(!under_ci(), "valgrind is not installed: .ci/run must `apt-get install -y valgrind`");
        eprintln!("SKIPPED: valgrind is not installed (under CI=true this test fails)");
        return;
    }
    let me = std::env::current_exe().expect("current_exe");
    let started = Instant::now();
    let out = Command::new("valgrind")
        .args([
            "--tool=memcheck",
            "--leak-check=full",
            "--errors-for-leak-kinds=definite",
            "--error-exitcode=1",
            "--show-leak-kinds=definite,indirect",
        ])
        .arg(&me)
        .args(["--exact", "c_api_host_cycles", "--nocapture", "--test-threads=1"])
        .env("WAFER_FMU_HOST_CYCLES", CYCLES.to_string())
        .output()
        .expect("run valgrind");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let keys = [
        "ERROR SUMMARY",
        "definitely lost",
        "indirectly lost",
        "possibly lost",
        "still reachable",
        "in use at exit",
        "total heap usage",
        "All heap blocks",
    ];
    let summary: Vec<&str> = stderr.lines().filter(|l| keys.iter().any(|k| l.contains(k))).collect();
    let host: Vec<&str> = stdout.lines().filter_map(|l| l.find("leak_host:").map(|at| &l[at..])).collect();
    println!("valgrind ({:.0} s): {}", started.elapsed().as_secs_f64(), host.join(" "));
    println!("{}", summary.join("\n"));
    let tail = || {
        let lines: Vec<&str> = stderr.lines().collect();
        lines[lines.len().saturating_sub(80)..].join("\n")
    };
    assert!(out.status.success(), "valgrind exited with {:?}:\n{stdout}\n{}", out.status, tail());
    assert!(
        stdout.contains(&format!("leak_host: {CYCLES} cycles")) && stdout.contains("1 passed"),
        "the host did not finish its {CYCLES} cycles:\n{stdout}\n{}",
        tail()
    );
    assert!(
        stderr.contains("ERROR SUMMARY: 0 errors from 0 contexts"),
        "memcheck reported errors:\n{}",
        tail()
    );
    let no_leak = stderr.contains("All heap blocks were freed");
    for kind in ["definitely lost", "indirectly lost"] {
        assert!(
            no_leak || stderr.contains(&format!("{kind}: 0 bytes in 0 blocks")),
            "memcheck: {kind} is not zero:\n{}",
            tail()
        );
    }
}
