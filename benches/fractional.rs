//! Cost of one sample of the fractional operator after `n` samples have been pushed:
//! the compressed [`FractionalIntegral`] (O(1) per sample) against the full-memory
//! Grunwald-Letnikov sum [`FullGl`] (O(n) per sample), n = 1e3, 1e4, 1e5, 1e6.
//!
//! Each state is prefilled once per n, then pushes are timed in chunks: after a chunk the
//! working copy goes back to the prefilled snapshot (untimed), so every timed push sees
//! between n and n + chunk samples of history (chunk <= n / 10).
//!
//! Full GL cannot be prefilled by pushing (that is O(n^2), minutes at 1e6): its state is
//! built directly, the exact weights and the same history, through its serde form (a mirror
//! struct with the same fields, checked against a real `FullGl` first). The two operators
//! are then checked to agree on the next sample before anything is timed.
//!
//! After criterion, `interleaved:` lines: compressed at 1e6 against at 1e3 (bursts of 100
//! pushes, 20000 rounds) and full GL against compressed at 1e5, each pair timed in
//! alternating bursts (medians): the ratios benches/run.sh checks, robust to other load on
//! the machine. Written to `$WAFER_BENCH_OUT/paired_fractional.json`.
//!
//! `cargo bench --bench fractional [-- FILTER]`; ids `fractional/compressed/<n>` and
//! `fractional/full_gl/<n>` (ns per push); the filter `paired` runs only the interleaved part.
//! Under `cargo test` (no `--bench`) each benchmark runs once and the pairs 3 rounds.

mod common;

use common::paired;
use criterion::{BenchmarkId, Criterion};
use serde::{Deserialize, Serialize};
use std::hint::black_box;
use std::time::{Duration, Instant};
use wafer_fmu::control::fractional::{gl_weights, FractionalIntegral, FullGl};

const BETA: f64 = 0.5; // 1 - eta with the paper's eta = 0.5
const T: f64 = 1e-3;
const SIZES: [usize; 4] = [1_000, 10_000, 100_000, 1_000_000];

/// sig^(1/2) of a sinusoidal tracking error in millimetres, as FOSTA feeds the operator.
fn signal(k: usize) -> f64 {
    let t = k as f64 * T;
    let e = 2e-3 * (2.0 * std::f64::consts::PI * 0.37 * t).sin()
        + 0.7e-3 * (2.0 * std::f64::consts::PI * 5.3 * t + 0.4).sin()
        + 1e-4;
    e.signum() * e.abs().sqrt()
}

/// The serde form of `FullGl` (same field order and types).
#[derive(Serialize, Deserialize)]
struct FullGlMirror {
    beta: f64,
    scale: f64,
    weights: Vec<f64>,
    history: Vec<f64>,
    value: f64,
}

/// A `FullGl` holding `history` (oldest first) with `weight_count >= history.len()` exact
/// weights, without the O(n^2) of pushing it.
fn full_gl_with_history(history: Vec<f64>, weight_count: usize) -> FullGl {
    // Check the mirror against the real type: same bytes both ways.
    let mut probe = FullGl::new(BETA, T).unwrap();
    for k in 0..5 {
        probe.push(signal(k));
    }
    let bytes = postcard::to_allocvec(&probe).unwrap();
    let mirror: FullGlMirror = postcard::from_bytes(&bytes).expect("FullGl's serde form changed");
    assert_eq!(postcard::to_allocvec(&mirror).unwrap(), bytes, "FullGl's serde form changed");
    assert_eq!(mirror.history.len(), 5);
    let built = FullGlMirror {
        beta: mirror.beta,
        scale: mirror.scale,
        weights: gl_weights(BETA, weight_count),
        history,
        value: 0.0,
    };
    postcard::from_bytes(&postcard::to_allocvec(&built).unwrap()).unwrap()
}

/// Something that takes one sample.
trait Push: Clone {
    fn push(&mut self, g: f64) -> f64;
}
impl Push for FractionalIntegral {
    fn push(&mut self, g: f64) -> f64 {
        FractionalIntegral::push(self, g)
    }
}
impl Push for FullGl {
    fn push(&mut self, g: f64) -> f64 {
        FullGl::push(self, g)
    }
}

/// A prefilled snapshot at n samples and a working copy that is timed for at most `chunk`
/// pushes before it is restored.
struct Runner<P: Push> {
    snapshot: P,
    work: P,
    n: usize,
    used: usize,
    chunk: usize,
    input: Vec<f64>,
}

impl<P: Push> Runner<P> {
    fn new(snapshot: P, n: usize, chunk: usize) -> Self {
        let input = (n..n + chunk + 1).map(signal).collect();
        let mut r = Runner { work: snapshot.clone(), snapshot, n, used: 0, chunk, input };
        r.restore();
        r
    }

    /// Back to n samples, then one untimed push (a cloned Vec is full: its first push
    /// reallocates, which is not the cost of a sample).
    fn restore(&mut self) {
        self.work = self.snapshot.clone();
        black_box(self.work.push(self.input[0]));
        self.used = 0;
    }

    fn time(&mut self, iters: u64) -> Duration {
        let mut total = Duration::ZERO;
        let mut left = iters;
        while left > 0 {
            if self.used == self.chunk {
                self.restore();
            }
            let batch = left.min((self.chunk - self.used) as u64) as usize;
            let start = Instant::now();
            for g in &self.input[1 + self.used..1 + self.used + batch] {
                black_box(self.work.push(black_box(*g)));
            }
            total += start.elapsed();
            self.used += batch;
            left -= batch as u64;
        }
        total
    }
}

type States = Vec<(usize, Runner<FractionalIntegral>, Runner<FullGl>)>;

/// Prefills both operators once per n (checking that they agree on the next sample).
fn prepare() -> States {
    let max = *SIZES.last().unwrap();
    let history: Vec<f64> = (0..max).map(signal).collect();
    let mut compressed = FractionalIntegral::new(BETA, T).unwrap();
    let mut pushed = 0;
    let mut states = Vec::new();
    for &n in &SIZES {
        for g in &history[pushed..n] {
            compressed.push(*g);
        }
        pushed = n;
        let chunk = (n / 10).min(10_000);
        let full = full_gl_with_history(history[..n].to_vec(), n + chunk + 2);
        assert_eq!(full.len(), n);
        // Both see the same next sample: they must agree to the design error (~1e-8).
        let (a, b) = (compressed.clone().push(signal(n)), full.clone().push(signal(n)));
        assert!((a - b).abs() <= 1e-7 * b.abs().max(1e-3), "n {n}: compressed {a} vs full GL {b}");
        states.push((n, Runner::new(compressed.clone(), n, chunk), Runner::new(full, n, chunk)));
    }
    states
}

fn bench(c: &mut Criterion, states: &mut States) {
    let mut group = c.benchmark_group("fractional");
    group.warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));
    // All compressed sizes back to back (then full GL), so that the flatness ratio compares
    // figures taken within seconds of each other.
    for (n, runner, _) in states.iter_mut() {
        assert_eq!(runner.n, *n);
        group.bench_function(BenchmarkId::new("compressed", *n), |bch| bch.iter_custom(|it| runner.time(it)));
    }
    for (n, _, runner) in states.iter_mut() {
        // Full GL: ~n ns per push; fewer samples at the largest n.
        group.sample_size(if *n >= 100_000 { 10 } else { 20 });
        group.bench_function(BenchmarkId::new("full_gl", *n), |bch| bch.iter_custom(|it| runner.time(it)));
    }
    group.finish();
}

// ------------------------------------------------------------------ interleaved pairs

/// The two ratios of the table, interleaved: compressed at 1e6 vs at 1e3 (bursts of 100
/// pushes), full GL vs compressed at 1e5 (2 pushes vs 100).
fn paired_measurements(states: &mut States, rounds: usize) -> String {
    let idx = |n: usize| SIZES.iter().position(|&m| m == n).unwrap();
    let (i3, i5, i6) = (idx(1_000), idx(100_000), idx(1_000_000));
    let (lo, hi) = states.split_at_mut(i6);
    let (c3, c6) = (&mut lo[i3].1, &mut hi[0].1);
    let flat = paired(rounds, || (c3.time(100), 100), || (c6.time(100), 100));
    let (_, c5, f5) = &mut states[i5];
    let gap = paired(rounds / 10 + 1, || (c5.time(100), 100), || (f5.time(2), 2));
    println!(
        "interleaved: compressed push {:.1} ns at 1e3, {:.1} ns at 1e6: ratio 1e6/1e3 {:.3} \
         (median of {rounds} rounds)",
        flat[0], flat[1], flat[2]
    );
    println!(
        "interleaved: at 1e5, compressed {:.1} ns, full GL {:.0} ns: ratio full/compressed {:.0}",
        gap[0], gap[1], gap[2]
    );
    format!(
        "{{\"compressed_1e3_ns\": {}, \"compressed_1e6_ns\": {}, \"flatness\": {}, \
         \"compressed_1e5_ns\": {}, \"full_gl_1e5_ns\": {}, \"full_over_compressed_1e5\": {}}}",
        flat[0], flat[1], flat[2], gap[0], gap[1], gap[2]
    )
}

/// criterion's main, then the interleaved pairs (`--bench` without a filter, or the filter
/// `paired`; a tiny run in test mode). With `WAFER_BENCH_OUT=DIR` they are also written to
/// DIR/paired_fractional.json.
fn main() {
    let mut states = prepare();
    let mut c = Criterion::default().configure_from_args();
    bench(&mut c, &mut states);
    c.final_summary();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let bench_mode = args.iter().any(|a| a == "--bench");
    let filters: Vec<&String> = args.iter().filter(|a| !a.starts_with('-')).collect();
    if filters.iter().any(|f| !"paired".contains(f.as_str())) {
        return;
    }
    let json = paired_measurements(&mut states, if bench_mode { 20_000 } else { 3 });
    if let (true, Some(dir)) = (bench_mode, std::env::var_os("WAFER_BENCH_OUT")) {
        std::fs::write(std::path::Path::new(&dir).join("paired_fractional.json"), json).unwrap();
    }
}
