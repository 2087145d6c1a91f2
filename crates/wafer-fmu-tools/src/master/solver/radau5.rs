//! The implicit method: the 3-stage Radau IIA collocation method of order 5 (L-stable,
//! stiffly accurate; Hairer, Wanner, *Solving ODEs II*, IV.8, the code RADAU5, and SciPy's
//! `Radau`, which this follows step for step):
//!
//! ```text
//! stages  Z_i = x(t + c_i h) - x,  c = ((4 - sqrt 6)/10, (4 + sqrt 6)/10, 1),
//!         Z = h (A (x) I) F(Z),  F_i = f(t + c_i h, x + Z_i),  x_1 = x + Z_3;
//! Newton  simplified, on W = (T^-1 (x) I) Z: A^-1 = T diag(mu_r, mu_c, conj mu_c) T^-1,
//!         one real system (mu_r / h - J) and one complex (mu_c / h - J) per iteration,
//!         stopped when its contraction says the iterate is within max(10 eps / rtol,
//!         min(0.03, rtol^1/2)) of the solution (at most 6 iterations);
//! error   err = (mu_r / h - J)^-1 (f(t, x) + (e . Z) / h)  (order 3; when the step was
//!         rejected before, once more through f(t, x + err));
//! control h_new = h * min(10, safety * min(1, (h / h_prev) (err_prev / err)^1/4) err^-1/4)
//!         (Gustafsson's predictive controller), kept (with its factorisations) when the
//!         factor is below 1.2;
//! dense   x(t + theta h) = x + Q (theta, theta^2, theta^3)^T, Q = Z^T P  (the collocation
//!         polynomial; it also predicts the next step's stages).
//! ```
//!
//! The Jacobian J = df/dx comes from the system ([`System::jacobian`]: the FMU's directional
//! derivatives) or from forward differences; it is kept across steps, and across restarts
//! after events, while the Newton iteration converges fast, and evaluated again when it
//! does not. The linear systems are factorised in place (LU with partial pivoting, in
//! `n x n` buffers allocated once): a step allocates nothing.

use super::{norm, Scale, Stepping, Work};
use crate::import::host::HostError;
use crate::master::solver::System;
use num_complex::Complex64;

const S6: f64 = 2.449_489_742_783_178;
/// The nodes c_i.
const C: [f64; 3] = [(4.0 - S6) / 10.0, (4.0 + S6) / 10.0, 1.0];
/// The error estimate's weights e_i.
const E: [f64; 3] = [(-13.0 - 7.0 * S6) / 3.0, (-13.0 + 7.0 * S6) / 3.0, -1.0 / 3.0];
/// The real eigenvalue of A^-1: 3 + 3^(2/3) - 3^(1/3).
const MU_REAL: f64 = 3.637_834_252_744_496;
/// The complex eigenvalue of A^-1: 3 + (3^(1/3) - 3^(2/3)) / 2 - i (3^(5/6) + 3^(7/6)) / 2.
const MU_COMPLEX: Complex64 = Complex64 { re: 2.681_082_873_627_752, im: -3.050_430_199_247_411 };
/// The eigenvectors of A: A = T diag(mu)^-1 T^-1.
const T: [[f64; 3]; 3] = [
    [0.09443876248897524, -0.14125529502095421, 0.03002919410514742],
    [0.25021312296533332, 0.20412935229379994, -0.38294211275726192],
    [1.0, 1.0, 0.0],
];
const TI: [[f64; 3]; 3] = [
    [4.17871859155190428, 0.32768282076106237, 0.52337644549944951],
    [-4.17871859155190428, -0.32768282076106237, 0.47662355450055044],
    [0.50287263494578682, -2.57192694985560522, 0.59603920482822492],
];
/// The dense output's coefficients.
const P: [[f64; 3]; 3] = [
    [13.0 / 3.0 + 7.0 * S6 / 3.0, -23.0 / 3.0 - 22.0 * S6 / 3.0, 10.0 / 3.0 + 5.0 * S6],
    [13.0 / 3.0 - 7.0 * S6 / 3.0, -23.0 / 3.0 + 22.0 * S6 / 3.0, 10.0 / 3.0 - 5.0 * S6],
    [1.0 / 3.0, -8.0 / 3.0, 10.0 / 3.0],
];
const NEWTON_MAXITER: usize = 6;

/// A value of a linear system: real or complex.
trait Entry:
    Copy
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + std::ops::SubAssign
{
    const ZERO: Self;
    fn magnitude(self) -> f64;
}

impl Entry for f64 {
    const ZERO: f64 = 0.0;
    fn magnitude(self) -> f64 {
        self.abs()
    }
}

impl Entry for Complex64 {
    const ZERO: Complex64 = Complex64 { re: 0.0, im: 0.0 };
    fn magnitude(self) -> f64 {
        self.re.abs() + self.im.abs()
    }
}

/// An `n x n` LU factorisation with partial pivoting, in place (row-major).
struct Lu<T> {
    n: usize,
    a: Vec<T>,
    pivot: Vec<usize>,
}

impl<T: Entry> Lu<T> {
    fn new(n: usize) -> Self {
        Lu { n, a: vec![T::ZERO; n * n], pivot: vec![0; n] }
    }

    /// Factorises the matrix in `a`; false when it is singular.
    fn factor(&mut self) -> bool {
        let n = self.n;
        for k in 0..n {
            let p = (k..n)
                .max_by(|&i, &j| self.a[i * n + k].magnitude().total_cmp(&self.a[j * n + k].magnitude()))
                .unwrap_or(k);
            self.pivot[k] = p;
            if !(self.a[p * n + k].magnitude() > 0.0) {
                return false;
            }
            if p != k {
                for j in 0..n {
                    self.a.swap(k * n + j, p * n + j);
                }
            }
            let d = self.a[k * n + k];
            for i in k + 1..n {
                let l = self.a[i * n + k] / d;
                self.a[i * n + k] = l;
                for j in k + 1..n {
                    let u = self.a[k * n + j];
                    self.a[i * n + j] -= l * u;
                }
            }
        }
        true
    }

    /// Solves A y = b in place.
    fn solve(&self, b: &mut [T]) {
        let n = self.n;
        for k in 0..n {
            b.swap(k, self.pivot[k]);
        }
        for i in 0..n {
            for j in 0..i {
                let l = self.a[i * n + j];
                let bj = b[j];
                b[i] -= l * bj;
            }
        }
        for i in (0..n).rev() {
            for j in i + 1..n {
                let u = self.a[i * n + j];
                let bj = b[j];
                b[i] -= u * bj;
            }
            b[i] = b[i] / self.a[i * n + i];
        }
    }
}

/// The implicit method's Jacobian, factorisations, stages and controller memory.
pub(super) struct Radau5 {
    n: usize,
    /// J, row-major.
    jac: Vec<f64>,
    have_jac: bool,
    /// J was evaluated at the start of the current step.
    jac_current: bool,
    lu_real: Lu<f64>,
    lu_complex: Lu<Complex64>,
    /// The step the factorisations are of (0: none).
    lu_h: f64,
    /// Z (3 x n, stage-major), W, F and scratch.
    z: Vec<f64>,
    w: Vec<f64>,
    fz: Vec<f64>,
    stage: Vec<f64>,
    x1: Vec<f64>,
    f_real: Vec<f64>,
    f_complex: Vec<Complex64>,
    err: Vec<f64>,
    /// Q of the last accepted step (n x 3) and its length; whether it continues into the
    /// next step (no restart since).
    q: Vec<f64>,
    q_h: f64,
    dense_valid: bool,
    /// The last accepted step and its error (the predictive controller's memory).
    h_prev: Option<f64>,
    err_prev: f64,
    newton_tol: f64,
}

impl Radau5 {
    pub(super) fn new(n: usize, rtol: f64) -> Self {
        let v = |m: usize| vec![0.0; m];
        Radau5 {
            n,
            jac: v(n * n),
            have_jac: false,
            jac_current: false,
            lu_real: Lu::new(n),
            lu_complex: Lu::new(n),
            lu_h: 0.0,
            z: v(3 * n),
            w: v(3 * n),
            fz: v(3 * n),
            stage: v(n),
            x1: v(n),
            f_real: v(n),
            f_complex: vec![Complex64::new(0.0, 0.0); n],
            err: v(n),
            q: v(3 * n),
            q_h: 0.0,
            dense_valid: false,
            h_prev: None,
            err_prev: 0.0,
            newton_tol: (10.0 * f64::EPSILON / rtol).max(0.03f64.min(rtol.sqrt())),
        }
    }

    /// After a restart (an event): the stages are not predicted from the last step, the
    /// controller starts afresh, and the Jacobian is kept but counted as old.
    pub(super) fn restart(&mut self) {
        self.dense_valid = false;
        self.h_prev = None;
        self.jac_current = false;
    }

    fn jacobian(
        &mut self,
        system: &mut dyn System,
        t: f64,
        x: &[f64],
        f: &[f64],
        nominal: &[f64],
        work: &mut Work,
    ) -> Result<(), HostError> {
        let n = self.n;
        work.jacobians += 1;
        if !system.jacobian(t, x, &mut self.jac)? {
            // Forward differences, column by column.
            self.stage.copy_from_slice(x);
            for j in 0..n {
                let delta = f64::EPSILON.sqrt() * x[j].abs().max(nominal[j]);
                let xj = self.stage[j];
                self.stage[j] = xj + delta;
                let delta = self.stage[j] - xj;
                system.derivatives(t, &self.stage, &mut self.err)?;
                work.evaluations += 1;
                for i in 0..n {
                    self.jac[i * n + j] = (self.err[i] - f[i]) / delta;
                }
                self.stage[j] = xj;
            }
        }
        self.have_jac = true;
        self.jac_current = true;
        self.lu_h = 0.0;
        Ok(())
    }

    fn factor(&mut self, h: f64, work: &mut Work) -> Result<(), HostError> {
        let n = self.n;
        let (mr, mc) = (MU_REAL / h, MU_COMPLEX / h);
        for i in 0..n {
            for j in 0..n {
                let d = if i == j { 1.0 } else { 0.0 };
                let jij = self.jac[i * n + j];
                self.lu_real.a[i * n + j] = mr * d - jij;
                self.lu_complex.a[i * n + j] = mc * d - Complex64::new(jij, 0.0);
            }
        }
        work.factorizations += 1;
        if !(self.lu_real.factor() && self.lu_complex.factor()) {
            return Err(HostError(format!(
                "Radau IIA: the Newton matrix is singular at the step {h:e} s (a Jacobian with a non-finite entry?)"
            )));
        }
        self.lu_h = h;
        Ok(())
    }

    /// The simplified Newton iteration for the stages at (t, x) over `h`, from the
    /// prediction in `self.z`. Returns (converged, iterations, rate).
    fn newton(
        &mut self,
        system: &mut dyn System,
        t: f64,
        x: &[f64],
        h: f64,
        scale: &Scale,
        work: &mut Work,
    ) -> Result<(bool, usize, f64), HostError> {
        let n = self.n;
        let (mr, mc) = (MU_REAL / h, MU_COMPLEX / h);
        for m in 0..n {
            for i in 0..3 {
                self.w[i * n + m] = (0..3).map(|k| TI[i][k] * self.z[k * n + m]).sum();
            }
        }
        let mut dw_norm_old: Option<f64> = None;
        let mut rate = f64::NAN;
        for k in 0..NEWTON_MAXITER {
            for i in 0..3 {
                for m in 0..n {
                    self.stage[m] = x[m] + self.z[i * n + m];
                }
                system.derivatives(t + C[i] * h, &self.stage, &mut self.fz[i * n..(i + 1) * n])?;
            }
            work.evaluations += 3;
            if !self.fz.iter().all(|v| v.is_finite()) {
                return Ok((false, k + 1, rate));
            }
            for m in 0..n {
                let (f0, f1, f2) = (self.fz[m], self.fz[n + m], self.fz[2 * n + m]);
                self.f_real[m] = TI[0][0] * f0 + TI[0][1] * f1 + TI[0][2] * f2 - mr * self.w[m];
                let re = TI[1][0] * f0 + TI[1][1] * f1 + TI[1][2] * f2;
                let im = TI[2][0] * f0 + TI[2][1] * f1 + TI[2][2] * f2;
                self.f_complex[m] =
                    Complex64::new(re, im) - mc * Complex64::new(self.w[n + m], self.w[2 * n + m]);
            }
            self.lu_real.solve(&mut self.f_real);
            self.lu_complex.solve(&mut self.f_complex);
            let (fr, fc) = (&self.f_real, &self.f_complex);
            let dw_norm = norm(3 * n, |j| {
                let (i, m) = (j / n, j % n);
                let d = match i {
                    0 => fr[m],
                    1 => fc[m].re,
                    _ => fc[m].im,
                };
                d / scale.get(m)
            });
            if let Some(old) = dw_norm_old {
                rate = dw_norm / old;
            }
            if dw_norm_old.is_some()
                && (rate >= 1.0
                    || rate.powi((NEWTON_MAXITER - k) as i32) / (1.0 - rate) * dw_norm > self.newton_tol)
            {
                return Ok((false, k + 1, rate));
            }
            for m in 0..n {
                self.w[m] += self.f_real[m];
                self.w[n + m] += self.f_complex[m].re;
                self.w[2 * n + m] += self.f_complex[m].im;
            }
            for m in 0..n {
                for i in 0..3 {
                    self.z[i * n + m] = (0..3).map(|k| T[i][k] * self.w[k * n + m]).sum();
                }
            }
            if dw_norm == 0.0 || (dw_norm_old.is_some() && rate / (1.0 - rate) * dw_norm < self.newton_tol) {
                return Ok((true, k + 1, rate));
            }
            dw_norm_old = Some(dw_norm);
        }
        Ok((false, NEWTON_MAXITER, rate))
    }

    /// One accepted step ([`Stepping`]). Returns the step taken.
    pub(super) fn step(&mut self, system: &mut dyn System, s: Stepping<'_>) -> Result<f64, HostError> {
        let Stepping { t, x, f, h, h_max, scale, work } = s;
        let n = self.n;
        if !self.have_jac {
            self.jacobian(system, t, x, f, scale.nominal(), work)?;
        }
        let mut rejected = false;
        loop {
            let (step, last) = super::trial(t, *h, h_max)?;
            if self.lu_h != step {
                self.factor(step, work)?;
            }
            // The prediction of the stages: the last step's collocation polynomial, or 0.
            if self.dense_valid {
                for i in 0..3 {
                    let theta = 1.0 + C[i] * step / self.q_h;
                    for m in 0..n {
                        let q = &self.q[m * 3..m * 3 + 3];
                        // x_prev + Q p(theta) - x, with x = x_prev + Q p(1).
                        let at = |th: f64| th * (q[0] + th * (q[1] + th * q[2]));
                        self.z[i * n + m] = at(theta) - at(1.0);
                    }
                }
            } else {
                self.z.fill(0.0);
            }
            scale.update(x, x);
            let (converged, iterations, rate) = self.newton(system, t, x, step, scale, work)?;
            if !converged {
                if !self.jac_current {
                    self.jacobian(system, t, x, f, scale.nominal(), work)?;
                    continue;
                }
                work.rejected += 1;
                *h = step * 0.5;
                continue;
            }
            for m in 0..n {
                self.x1[m] = x[m] + self.z[2 * n + m];
                let ze: f64 = (0..3).map(|i| E[i] * self.z[i * n + m]).sum::<f64>() / step;
                self.err[m] = f[m] + ze;
                // Kept in f_real for the stabilised estimate.
                self.f_real[m] = ze;
            }
            self.lu_real.solve(&mut self.err);
            scale.update(x, &self.x1);
            let mut error = norm(n, |m| self.err[m] / scale.get(m));
            let safety = 0.9 * (2 * NEWTON_MAXITER + 1) as f64 / (2 * NEWTON_MAXITER + iterations) as f64;
            if rejected && error > 1.0 {
                for m in 0..n {
                    self.stage[m] = x[m] + self.err[m];
                }
                system.derivatives(t, &self.stage, &mut self.err)?;
                work.evaluations += 1;
                for m in 0..n {
                    self.err[m] += self.f_real[m];
                }
                self.lu_real.solve(&mut self.err);
                error = norm(n, |m| self.err[m] / scale.get(m));
            }
            if !(error <= 1.0) {
                work.rejected += 1;
                rejected = true;
                let factor = self.predict(step, error);
                *h = step * (safety * factor).max(0.2);
                continue;
            }
            // Accepted.
            work.steps += 1;
            let recompute_jac = iterations > 2 && rate > 1e-3;
            let mut factor = (safety * self.predict(step, error)).min(10.0);
            if !recompute_jac && factor < 1.2 {
                factor = 1.0;
            }
            let t1 = if last { t + h_max } else { t + step };
            for m in 0..n {
                for k in 0..3 {
                    self.q[m * 3 + k] = (0..3).map(|i| self.z[i * n + m] * P[i][k]).sum();
                }
            }
            self.q_h = step;
            self.dense_valid = true;
            x.copy_from_slice(&self.x1);
            system.derivatives(t1, x, f)?;
            work.evaluations += 1;
            if recompute_jac {
                self.jacobian(system, t1, x, f, scale.nominal(), work)?;
            } else {
                self.jac_current = false;
            }
            self.h_prev = Some(step);
            self.err_prev = error;
            // A step cut to land on the stop time keeps the proposal it was cut from.
            *h = if last { (step * factor).max(*h) } else { step * factor };
            return Ok(step);
        }
    }

    /// Gustafsson's predicted factor (SciPy's `predict_factor`).
    fn predict(&self, h: f64, error: f64) -> f64 {
        let multiplier = match self.h_prev {
            Some(hp) if error != 0.0 => h / hp * (self.err_prev / error).powf(0.25),
            _ => 1.0,
        };
        multiplier.min(1.0) * error.powf(-0.25)
    }

    /// The collocation polynomial at theta in [0, 1] of the last accepted step from `x0`.
    pub(super) fn interpolate(&self, x0: &[f64], theta: f64, out: &mut [f64]) {
        for (m, o) in out.iter_mut().enumerate() {
            let q = &self.q[m * 3..m * 3 + 3];
            *o = x0[m] + theta * (q[0] + theta * (q[1] + theta * q[2]));
        }
    }
}
