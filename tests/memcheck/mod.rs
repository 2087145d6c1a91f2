//! valgrind's memcheck over one test of the running test binary, shared by the FMI 2.0
//! (`tests/memory.rs`) and FMI 3.0 (`tests/memory_fmi3.rs`) memory tests.

use std::io::Write;
use std::process::Command;
use std::time::Instant;

/// Whether the tests run in CI (`CI` is `true`, as `.ci/run` sets it, or `1`: the same test
/// as `tests/run.sh` and `tests/python/conftest.py`), where a missing tool is a failure.
pub fn under_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| matches!(v.trim().to_ascii_lowercase().as_str(), "true" | "1"))
}

fn valgrind_installed() -> bool {
    Command::new("valgrind").arg("--version").output().is_ok_and(|o| o.status.success())
}

/// Runs the test `test` of the current test binary under memcheck, with `env` set to
/// `cycles`; the test prints "`marker`: `cycles` cycles". Asserts that it passed with no
/// memcheck error and nothing definitely or indirectly lost. Without valgrind it fails under
/// CI and prints why it skips elsewhere.
pub fn run_clean(test: &str, env: &str, marker: &str, cycles: usize) {
    if !valgrind_installed() {
        assert!(!under_ci(), "valgrind is not installed: .ci/run must `apt-get install -y valgrind`");
        // Straight to the process's stderr: the test harness captures eprintln!, and a skip
        // must be seen.
        let _ = writeln!(
            std::io::stderr(),
            "SKIPPED {test}: valgrind is not installed (apt-get install valgrind; under CI this test fails)"
        );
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
        .args(["--exact", test, "--nocapture", "--test-threads=1"])
        .env(env, cycles.to_string())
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
    let host: Vec<&str> =
        stdout.lines().filter_map(|l| l.find(&format!("{marker}:")).map(|at| &l[at..])).collect();
    println!("valgrind ({:.0} s): {}", started.elapsed().as_secs_f64(), host.join(" "));
    println!("{}", summary.join("\n"));
    let tail = || {
        let lines: Vec<&str> = stderr.lines().collect();
        lines[lines.len().saturating_sub(80)..].join("\n")
    };
    assert!(out.status.success(), "valgrind exited with {:?}:\n{stdout}\n{}", out.status, tail());
    assert!(
        stdout.contains(&format!("{marker}: {cycles} cycles")) && stdout.contains("1 passed"),
        "the host did not finish its {cycles} cycles:\n{stdout}\n{}",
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
