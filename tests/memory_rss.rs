//! Resident memory of a host stays flat while the ANN-FSA controller FMU runs: its
//! fractional-order operator keeps a compressed memory of fixed size, so 1e7 samples must
//! not cost more memory than 1e4 (a full Grunwald-Letnikov memory would hold 8 bytes per
//! sample and more: 80 MB at 1e7). Measured as VmRSS of /proc/self/status of this test
//! process (its own test binary, so that no other test allocates meanwhile), driving the
//! FMU through the C API. The serialized FMU state must not grow either.
//! 1e7 samples take about 2 s in release.

mod common;

use common::*;
use std::time::Instant;

/// Samples per communication step (h = 10 T).
const PER_STEP: u64 = 10;
/// Allowed growth of VmRSS between 1e4 samples and the end [KiB].
const MAX_GROWTH_KIB: i64 = 1024;

/// VmRSS [KiB] of this process.
fn vm_rss_kib() -> i64 {
    let status = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .expect("VmRSS in /proc/self/status")
}

fn state_size(i: &Inst) -> usize {
    let mut s = std::ptr::null_mut();
    i.ok(i.get_state(&mut s), "fmi2GetFMUstate");
    let (st, n) = i.state_size(s);
    i.ok(st, "fmi2SerializedFMUstateSize");
    i.ok(i.free_state(&mut s), "fmi2FreeFMUstate");
    n
}

#[test]
fn resident_memory_stays_flat_over_ann_fsa_samples() {
    let total: u64 = 10_000_000;
    let i = Inst::new(Model::Controller);
    i.init(0.0, None);
    assert_eq!(i.integer(ctrl::vr::ALGORITHM), 4, "the default algorithm is ANN_FSA");
    let period = i.real(ctrl::vr::SAMPLE_PERIOD);
    let h = PER_STEP as f64 * period;
    let inputs = [
        ctrl::vr::POSITION_MEASURED,
        ctrl::vr::REFERENCE_POSITION,
        ctrl::vr::REFERENCE_VELOCITY,
        ctrl::vr::REFERENCE_ACCELERATION,
    ];
    let mut t = 0.0;
    let mut done = 0u64;
    let mut run = |upto: u64| {
        while done < upto {
            use std::f64::consts::PI;
            let w = 2.0 * PI * 0.2;
            let r = 0.02 * (w * t).sin();
            let e = 3e-6 * (2.0 * PI * 5.0 * t).sin();
            let v = [r + e, r, 0.02 * w * (w * t).cos(), -0.02 * w * w * (w * t).sin()];
            let s = i.set_real(&inputs, &v);
            if s != fmi2OK {
                i.ok(s, "inputs");
            }
            let s = i.do_step(t, h);
            if s != fmi2OK {
                i.ok(s, &format!("fmi2DoStep({t}, {h})"));
            }
            t += h;
            done += PER_STEP;
        }
    };
    let started = Instant::now();
    run(10_000);
    let (rss0, size0) = (vm_rss_kib(), state_size(&i));
    run(total);
    let (rss1, size1) = (vm_rss_kib(), state_size(&i));
    let took = started.elapsed().as_secs_f64();
    let (s, out) = i.get_real(&Model::Controller.outputs());
    i.ok(s, "outputs");
    assert!(out.iter().all(|x| x.is_finite()), "outputs {out:?}");
    println!(
        "ANN-FSA through the C API: VmRSS {rss0} KiB after 1e4 samples, {rss1} KiB after {total:.0e} samples \
         ({:+} KiB); FMU state {size0} -> {size1} bytes; {took:.1} s ({:.0} ns/sample)",
        rss1 - rss0,
        took * 1e9 / total as f64,
        total = total as f64
    );
    assert!(
        rss1 - rss0 < MAX_GROWTH_KIB,
        "VmRSS grew by {} KiB between 1e4 and {total} samples (limit {MAX_GROWTH_KIB} KiB)",
        rss1 - rss0
    );
    assert_eq!(size0, size1, "the serialized FMU state grew");
}
