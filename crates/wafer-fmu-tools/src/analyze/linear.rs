//! A linear plant as a state-space model, one source of the plant's frequency response:
//!
//! ```text
//! x' = A x + B u,   y = C x + D u              (u: current [A], y: position [m])
//! P(s) = C (s I - A)^-1 B + D                  (the continuous response, for the Bode plot)
//! ```
//!
//! The controller holds its command over each sample period T (zero-order hold) and samples
//! the position at k T, so what it sees is the ZOH equivalent
//!
//! ```text
//! x_{k+1} = Phi x_k + Gamma u_k,   y_k = C x_k + D u_k
//! [Phi Gamma; 0 I] = exp([A B; 0 0] T)         (one matrix exponential, nalgebra's Pade)
//! P_d(z) = C (z I - Phi)^-1 Gamma + D,         z = exp(j w T)
//! ```
//!
//! exact for any A (singular included: a double integrator needs no inverse of A). The
//! model comes from the nominal model (A_bar, B_bar), from a TOML file of the user's
//! (`wafer-fmu analyze --linear-model FILE.toml`: `a`, `b`, `c`, `d` as arrays of rows), or
//! from a Model Exchange FMU's linearisation at the operating point.

use nalgebra::{DMatrix, DVector};
use num_complex::Complex64;

/// A single-input single-output state-space model, continuous time.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    pub a: DMatrix<f64>,
    pub b: DVector<f64>,
    pub c: DVector<f64>,
    pub d: f64,
}

/// Its zero-order-hold equivalent at period `dt`.
#[derive(Debug, Clone, PartialEq)]
pub struct Discrete {
    pub phi: DMatrix<f64>,
    pub gamma: DVector<f64>,
    pub c: DVector<f64>,
    pub d: f64,
    pub dt: f64,
}

/// `C (z I - M)^-1 v + d` for a complex z (LU with partial pivoting).
fn resolvent(m: &DMatrix<f64>, v: &DVector<f64>, c: &DVector<f64>, d: f64, z: Complex64) -> Complex64 {
    let n = m.nrows();
    let lhs = DMatrix::<Complex64>::from_fn(n, n, |i, j| {
        let diag = if i == j { z } else { Complex64::new(0.0, 0.0) };
        diag - m[(i, j)]
    });
    let rhs = DVector::<Complex64>::from_fn(n, |i, _| Complex64::new(v[i], 0.0));
    match lhs.lu().solve(&rhs) {
        Some(x) => x.iter().zip(c.iter()).map(|(xi, ci)| xi * ci).sum::<Complex64>() + d,
        // z is an eigenvalue of M: a pole on the imaginary axis or the unit circle.
        None => Complex64::new(f64::INFINITY, 0.0),
    }
}

impl StateSpace {
    /// The nominal model P(s) = b/(s (s - a)) with states (position, velocity).
    pub fn nominal(a: f64, b: f64) -> StateSpace {
        StateSpace {
            a: DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, a]),
            b: DVector::from_row_slice(&[0.0, b]),
            c: DVector::from_row_slice(&[1.0, 0.0]),
            d: 0.0,
        }
    }

    /// A model from its matrices as rows (`b` a column of n rows of one value or a flat
    /// list, `c` one row, `d` one value), checked for consistent, finite entries. `what`
    /// names the source in the errors.
    pub fn from_rows(a: &[Vec<f64>], b: &[f64], c: &[f64], d: f64, what: &str) -> Result<StateSpace, String> {
        let n = a.len();
        if n == 0 {
            return Err(format!("{what}: a has no rows; expected an n x n matrix, n >= 1"));
        }
        if let Some((i, row)) = a.iter().enumerate().find(|(_, r)| r.len() != n) {
            return Err(format!(
                "{what}: row {} of a has {} entries; expected {n} (a is n x n)",
                i + 1,
                row.len()
            ));
        }
        if b.len() != n {
            return Err(format!("{what}: b has {} entries; expected {n} (one input, n states)", b.len()));
        }
        if c.len() != n {
            return Err(format!("{what}: c has {} entries; expected {n} (one output, n states)", c.len()));
        }
        let all = a.iter().flatten().chain(b).chain(c).chain(std::iter::once(&d));
        if let Some(x) = all.into_iter().find(|x| !x.is_finite()) {
            return Err(format!("{what}: entry {x} is not finite; expected finite numbers"));
        }
        Ok(StateSpace {
            a: DMatrix::from_fn(n, n, |i, j| a[i][j]),
            b: DVector::from_row_slice(b),
            c: DVector::from_row_slice(c),
            d,
        })
    }

    /// A model from a TOML file's text: `a = [[...], ...]`, `b = [...]`, `c = [...]`,
    /// `d = 0.0` (optional, default 0), in SI units (input current [A], output position [m]).
    pub fn from_toml(text: &str, what: &str) -> Result<StateSpace, String> {
        #[derive(serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        struct File {
            a: Vec<Vec<f64>>,
            b: Vec<f64>,
            c: Vec<f64>,
            #[serde(default)]
            d: f64,
        }
        let f: File = toml::from_str(text).map_err(|e| {
            format!(
                "{what}: {e}; expected a = [[...], ...] (n x n), b = [...] (n), c = [...] (n), d = number"
            )
        })?;
        Self::from_rows(&f.a, &f.b, &f.c, f.d, what)
    }

    /// Number of states.
    pub fn order(&self) -> usize {
        self.a.nrows()
    }

    /// P(j w).
    pub fn continuous(&self, w: f64) -> Complex64 {
        resolvent(&self.a, &self.b, &self.c, self.d, Complex64::new(0.0, w))
    }

    /// The zero-order-hold equivalent at period `dt`: `exp([A B; 0 0] dt)`.
    pub fn zoh(&self, dt: f64) -> Discrete {
        let n = self.order();
        let mut m = DMatrix::<f64>::zeros(n + 1, n + 1);
        m.view_mut((0, 0), (n, n)).copy_from(&(&self.a * dt));
        m.view_mut((0, n), (n, 1)).copy_from(&(&self.b * dt));
        let e = m.exp();
        Discrete {
            phi: e.view((0, 0), (n, n)).into_owned(),
            gamma: e.view((0, n), (n, 1)).column(0).into_owned(),
            c: self.c.clone(),
            d: self.d,
            dt,
        }
    }
}

impl Discrete {
    /// P_d(exp(j w dt)).
    pub fn at(&self, w: f64) -> Complex64 {
        resolvent(&self.phi, &self.gamma, &self.c, self.d, Complex64::from_polar(1.0, w * self.dt))
    }

    /// The first `n` samples of the response to a unit pulse held over one period.
    pub fn pulse(&self, n: usize) -> Vec<f64> {
        let mut x = DVector::<f64>::zeros(self.phi.nrows());
        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            let u = if k == 0 { 1.0 } else { 0.0 };
            out.push(self.c.dot(&x) + self.d * u);
            x = &self.phi * x + &self.gamma * u;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analyze::zoh_nominal_plant;

    #[test]
    fn the_zoh_of_the_nominal_model_is_the_closed_form() {
        let (a, b, t) = (-1.092, 3.9124, 1e-3);
        let d = StateSpace::nominal(a, b).zoh(t);
        let closed = zoh_nominal_plant(a, b, t);
        for f in [0.1, 1.0, 10.0, 30.0, 100.0, 300.0, 490.0] {
            let w = 2.0 * std::f64::consts::PI * f;
            let (x, y) = (d.at(w), closed.at(w));
            assert!((x - y).norm() <= 1e-9 * y.norm(), "f = {f} Hz: {x} vs {y}");
        }
        // The double integrator (A = 0), which the closed form cannot take.
        let di = StateSpace::nominal(0.0, b).zoh(t);
        let w = 2.0 * std::f64::consts::PI * 30.0;
        let z = Complex64::from_polar(1.0, w * t);
        let want = b * t * t / 2.0 * (z + 1.0) / ((z - 1.0) * (z - 1.0));
        assert!((di.at(w) - want).norm() <= 1e-12 * want.norm(), "{} vs {want}", di.at(w));
    }

    #[test]
    fn the_continuous_response_is_the_transfer_function() {
        let (a, b) = (-1.092, 3.9124);
        let p = StateSpace::nominal(a, b);
        for w in [0.5, 5.0, 200.0, 3000.0] {
            let jw = Complex64::new(0.0, w);
            let want = b / (jw * (jw - a));
            assert!((p.continuous(w) - want).norm() <= 1e-12 * want.norm());
        }
    }

    #[test]
    fn a_model_file_is_checked_with_what_was_expected() {
        let ok = StateSpace::from_toml("a = [[0, 1], [0, -1]]\nb = [0, 3]\nc = [1, 0]\n", "m.toml").unwrap();
        assert_eq!(ok.order(), 2);
        let e = StateSpace::from_toml("a = [[0, 1], [0]]\nb = [0, 3]\nc = [1, 0]\n", "m.toml").unwrap_err();
        assert!(e.contains("row 2 of a has 1 entries; expected 2"), "{e}");
        let e = StateSpace::from_toml("a = [[0, 1], [0, -1]]\nb = [0]\nc = [1, 0]\n", "m.toml").unwrap_err();
        assert!(e.contains("b has 1 entries; expected 2"), "{e}");
    }
}
