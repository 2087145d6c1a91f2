//! Shared by the benchmarks: interleaved timing of two routines.

use std::time::Duration;

/// Interleaved timing of two routines, robust to other load on the machine (a build on
/// the other core shifts both alike): each round times one burst of `a` and one of `b`
/// (the order alternating); returns the medians of ns per operation and of the per-round
/// ratio b / a.
pub fn paired(
    rounds: usize,
    mut a: impl FnMut() -> (Duration, u64),
    mut b: impl FnMut() -> (Duration, u64),
) -> [f64; 3] {
    let per_op = |(d, n): (Duration, u64)| d.as_nanos() as f64 / n as f64;
    let (mut xa, mut xb, mut ratio) = (Vec::new(), Vec::new(), Vec::new());
    for r in 0..rounds {
        let (ta, tb) = if r % 2 == 0 {
            let ta = per_op(a());
            (ta, per_op(b()))
        } else {
            let tb = per_op(b());
            (per_op(a()), tb)
        };
        xa.push(ta);
        xb.push(tb);
        ratio.push(tb / ta);
    }
    [median(xa), median(xb), median(ratio)]
}

pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
