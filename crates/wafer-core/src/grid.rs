//! Instants on a sample grid (`docs/model.md` §1.4).
//!
//! Every model samples on a grid `t_0 + k period` (the controller's samples, the plant's
//! substeps and sensor, the trajectory's output grid). A communication point within
//! [`INSTANT_TOLERANCE`] periods of a grid instant is that instant, computed from the integer
//! index `k`, so that every master's rounding of the same instant gives the same result.

/// Sample instants (of the controller, the plant's substeps and its sensor) and
/// communication points closer than this fraction of a period are the same instant.
///
/// One period in 10^6 (1 ns at the 1 ms sample period, 0.1 ns at the plant's 0.1 ms
/// substep) is far above the rounding of any master's clock (t = n h; t accumulated by
/// adding h, off by about 6e-13 s after 6796 steps of 1 ms; libcosim's nanosecond grid) and
/// far below any step a master means to take. A master that keeps its time within this
/// tolerance of the FMUs' grid gets bit-identical results, however it computes t.
pub const INSTANT_TOLERANCE: f64 = 1e-6;

/// `t` read on the grid `t_0 + k period`: the grid instant within [`INSTANT_TOLERANCE`]
/// periods of it (computed from the integer k, so every master's rounding of the same
/// instant gives the same value), or `t` itself when it lies off the grid; with the index k
/// of the last grid instant at or before it.
pub fn on_grid(t: f64, t0: f64, period: f64) -> (f64, f64) {
    #[cfg(not(feature = "std"))]
    use crate::math::Float;
    let u = (t - t0) / period;
    let k = u.round();
    if (u - k).abs() <= INSTANT_TOLERANCE {
        (t0 + k * period, k)
    } else {
        (t, u.floor())
    }
}

/// The instant of [`on_grid`].
pub fn grid_instant(t: f64, t0: f64, period: f64) -> f64 {
    on_grid(t, t0, period).0
}
