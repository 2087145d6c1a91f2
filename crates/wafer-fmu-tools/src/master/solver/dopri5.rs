//! The explicit method: the Dormand-Prince 5(4) pair with local extrapolation (the
//! coefficients of the co-simulation plant, [`wafer_core::plant::dopri5`]), its
//! continuous extension of order 4 and Hairer's stiffness test (Hairer, Norsett, Wanner,
//! *Solving ODEs I*, II.6 and IV.2; the code DOPRI5):
//!
//! ```text
//! k_1 = f(t, x),  k_i = f(t + c_i h, x + h sum_j a_ij k_j)  (i = 2..6),
//! x_1 = x + h sum_i b_i k_i,  k_7 = f(t + h, x_1)  (the next step's k_1: FSAL),
//! err = || h sum_i e_i k_i ||  (e = b - b*: the 4th-order companion),
//! x(t + theta h) = x + theta (r_1 + (1 - theta) (r_2 + theta (r_3 + (1 - theta) r_4))),
//!   r_1 = x_1 - x,  r_2 = h k_1 - r_1,  r_3 = r_1 - h k_7 - r_2,  r_4 = h sum_i d_i k_i,
//! stiffness: h |lambda| ~ h ||k_7 - k_6|| / ||x_1 - x_6||  (stages 6 and 7 both at t + h).
//! ```
//!
//! The step size follows the PI controller of DOPRI5 (`h_new = h / fac`, `fac = err^0.17 /
//! err_prev^0.04 / 0.9` within [1/10, 5]; no growth right after a rejection). A step with
//! `h |lambda|` above 3.25 (the boundary of the method's stability region along the negative
//! axis) in 15 accepted steps without 6 below it in between marks the system stiff.

use super::{norm, Stepping, Stiffness, StiffnessTest};
use crate::import::host::HostError;
use crate::master::solver::System;
use wafer_core::plant::dopri5::{A2, A3, A4, A5, A6, B, C, E};

/// The dense output's weights d_i (DOPRI5's `contd5`; d_2 = 0).
const D: [f64; 7] = [
    -12715105075.0 / 11282082432.0,
    0.0,
    87487479700.0 / 32700410799.0,
    -10690763975.0 / 1880347072.0,
    701980252875.0 / 199316789632.0,
    -1453857185.0 / 822651844.0,
    69997945.0 / 29380423.0,
];

/// The stability boundary along the negative axis, for the stiffness test
/// ([`StiffnessTest`]).
const STIFF_H_LAMBDA: f64 = 3.25;

/// The explicit method's stages, continuous extension and controller memory.
pub(super) struct Dopri5 {
    k: [Vec<f64>; 7],
    /// The stage points x_2 .. x_6 in turn; after a step x_6 (for the stiffness test).
    x6: Vec<f64>,
    x1: Vec<f64>,
    /// The last accepted step's size: its continuous extension is made from it, `k` and
    /// `x1` when it is asked for (root finding), not after every step.
    h_last: f64,
    /// `err_prev^0.04`, of the last accepted error `err_prev` (at least 1e-4): the
    /// controller's memory.
    err_prev_pow: f64,
    stiffness: StiffnessTest,
}

impl Dopri5 {
    pub(super) fn new(n: usize) -> Self {
        let v = || vec![0.0; n];
        Dopri5 {
            k: std::array::from_fn(|_| v()),
            x6: v(),
            x1: v(),
            h_last: 0.0,
            err_prev_pow: 1e-4f64.powf(0.04),
            stiffness: StiffnessTest::default(),
        }
    }

    /// One accepted step ([`Stepping`]). Returns the step taken and what the stiffness
    /// test found.
    pub(super) fn step(
        &mut self,
        system: &mut dyn System,
        s: Stepping<'_>,
    ) -> Result<(f64, Stiffness), HostError> {
        let Stepping { t, x, f, h, h_max, scale, work } = s;
        let n = x.len();
        let mut rejected = false;
        self.k[0].copy_from_slice(f);
        loop {
            let (step, last) = super::trial(t, *h, h_max)?;
            for (i, a) in [&A2[..], &A3, &A4, &A5, &A6].into_iter().enumerate() {
                super::combine(&self.k, a, x, step, &mut self.x6);
                system.derivatives(t + C[i + 1] * step, &self.x6, &mut self.k[i + 1])?;
            }
            super::combine(&self.k, &B, x, step, &mut self.x1);
            let t1 = if last { t + h_max } else { t + step };
            system.derivatives(t1, &self.x1, &mut self.k[6])?;
            work.evaluations += 6;
            scale.update(x, &self.x1);
            let err = norm(n, |m| {
                let mut s = 0.0;
                for (j, e) in E.iter().enumerate() {
                    s += e * self.k[j][m];
                }
                step * s / scale.get(m)
            });
            let fac11 = err.powf(0.17);
            if err <= 1.0 {
                let mut fac = (fac11 / self.err_prev_pow / 0.9).clamp(0.1, 5.0);
                if rejected {
                    fac = fac.max(1.0);
                }
                self.err_prev_pow = err.max(1e-4).powf(0.04);
                self.h_last = step;
                work.steps += 1;
                let stiffness = self.stiffness.record(
                    step,
                    (&self.k[6], &self.k[5]),
                    (&self.x1, &self.x6),
                    STIFF_H_LAMBDA,
                );
                x.copy_from_slice(&self.x1);
                f.copy_from_slice(&self.k[6]);
                // A step cut to land on the stop time says little about the next one.
                *h = if last { (step / fac).max(*h) } else { step / fac };
                return Ok((step, stiffness));
            }
            work.rejected += 1;
            rejected = true;
            *h = step / (fac11 / 0.9).min(5.0);
        }
    }

    /// The continuous extension at theta in [0, 1] of the last accepted step from `x0`.
    pub(super) fn interpolate(&self, x0: &[f64], theta: f64, out: &mut [f64]) {
        let (step, s) = (self.h_last, 1.0 - theta);
        for m in 0..out.len() {
            let r1 = self.x1[m] - x0[m];
            let r2 = step * self.k[0][m] - r1;
            let r3 = r1 - step * self.k[6][m] - r2;
            let mut sum = 0.0;
            for (j, d) in D.iter().enumerate() {
                sum += d * self.k[j][m];
            }
            let r4 = step * sum;
            out[m] = x0[m] + theta * (r1 + s * (r2 + theta * (r3 + s * r4)));
        }
    }
}
