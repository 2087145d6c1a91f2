//! `step` of every controller and `push` of the fractional operator allocate nothing
//! (STYLE 4: buffers are allocated in `new` only). A counting global allocator, per thread so
//! that tests running in parallel do not disturb each other, observes it.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use wafer_fmu::control::ann_fsa::{AnnFsa, AnnFsaParams};
use wafer_fmu::control::fosta::{Fosta, FostaParams};
use wafer_fmu::control::fractional::FractionalIntegral;
use wafer_fmu::control::pid::{Pid, PidParams};
use wafer_fmu::control::smc::{Smc, SmcParams};
use wafer_fmu::control::{Controller, Sample};

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

struct Counting;

fn count() {
    // `try_with`: the counter may already be gone while the thread shuts down.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: every call is forwarded unchanged to the system allocator; counting touches only a
// const-initialised thread-local `Cell<u64>`, which neither allocates nor unwinds.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(|c| c.get())
}

fn sample(k: usize) -> Sample {
    let t = k as f64 * 1e-3;
    let r = 0.01 * (1.0 - (2.0 * t).cos());
    Sample {
        position_measured: r + 2e-6 * (37.0 * t).sin(),
        reference_position: r,
        reference_velocity: 0.02 * (2.0 * t).sin(),
        reference_acceleration: 0.04 * (2.0 * t).cos(),
    }
}

fn assert_steps_do_not_allocate(name: &str, c: &mut dyn Controller) {
    // Warm up past the first samples (and the fractional head), then count.
    for k in 0..100 {
        c.step(&sample(k)).unwrap();
    }
    let before = allocations();
    for k in 100..5_000 {
        c.step(&sample(k)).unwrap();
    }
    c.reset();
    for k in 0..100 {
        c.step(&sample(k)).unwrap();
    }
    assert_eq!(allocations() - before, 0, "{name}: step or reset allocated");
}

#[test]
fn controller_steps_do_not_allocate() {
    let mut smc = Smc::new(SmcParams::default()).unwrap();
    let mut fosta = Fosta::new(FostaParams::default()).unwrap();
    let mut ann = AnnFsa::new(AnnFsaParams::default()).unwrap();
    let filtered =
        AnnFsaParams { dz_filter_cutoff: 50.0, w_max: 1.0, leakage: 0.1, ..AnnFsaParams::default() };
    let mut ann_options = AnnFsa::new(filtered).unwrap();
    let mut pid = Pid::new(PidParams::default()).unwrap();
    assert_steps_do_not_allocate("SMC", &mut smc);
    assert_steps_do_not_allocate("FOSTA", &mut fosta);
    assert_steps_do_not_allocate("ANN-FSA", &mut ann);
    assert_steps_do_not_allocate("ANN-FSA with filter, projection and leakage", &mut ann_options);
    assert_steps_do_not_allocate("PID", &mut pid);
    // A rejected sample does not allocate either (the error carries a static name).
    let before = allocations();
    let bad = Sample { position_measured: f64::NAN, ..sample(0) };
    assert!(ann.step(&bad).is_err());
    assert_eq!(allocations() - before, 0);
}

#[test]
fn fractional_push_does_not_allocate_and_the_counter_works() {
    let mut op = FractionalIntegral::new(0.5, 1e-3).unwrap();
    let before = allocations();
    let mut last = 0.0;
    for k in 0..20_000 {
        last = op.push((k as f64 * 1e-3).sin());
        let _ = op.preview(last);
    }
    assert_eq!(allocations() - before, 0);
    assert!(last.is_finite());
    // The counter sees allocations (so the zeros above mean something).
    let v: Vec<f64> = std::hint::black_box(Vec::with_capacity(8));
    assert!(allocations() > before);
    drop(v);
}
