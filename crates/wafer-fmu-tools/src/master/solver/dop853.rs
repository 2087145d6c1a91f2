//! The explicit method of high order: the Dormand-Prince 8(5,3) pair with its continuous
//! extension of order 7 (Hairer, Norsett, Wanner, *Solving ODEs I*, II.10, the code DOP853;
//! the coefficients as in SciPy's `DOP853`), for a plant whose steps are bounded by accuracy
//! over many steps per communication interval (a lightly damped mode at a tight tolerance),
//! where the 8th order takes far longer steps than DOPRI5:
//!
//! ```text
//! k_1 = f(t, x),  k_i = f(t + c_i h, x + h sum_j a_ij k_j)  (i = 2..12),
//! x_1 = x + h sum_i b_i k_i,  k_13 = f(t + h, x_1)  (the next step's k_1),
//! e5 = sum_i E5_i k_i / sc,  e3 = sum_i E3_i k_i / sc,
//! err = h ||e5||^2 / sqrt(n (||e5||^2 + 0.01 ||e3||^2)),
//! h_new = h min(10, max(0.2, 0.9 err^(-1/8)))  (no growth right after a rejection),
//! x(t + theta h) = x + theta (F_1 + (1 - theta) (F_2 + theta (F_3 + (1 - theta) (F_4 + ...)))),
//!   F_1 = x_1 - x,  F_2 = h k_1 - F_1,  F_3 = 2 F_1 - h (k_1 + k_13),  F_4..7 = h D k
//!   (with three more stages k_14..16, evaluated only when the extension is used),
//! stiffness: h |lambda| ~ h ||k_13 - k_12|| / ||x_1 - x_12||  (stage 12 at t + h).
//! ```
//!
//! A step with `h |lambda|` above 6.1 (the method's stability boundary along the negative
//! axis) in 15 accepted steps without 6 below it in between marks the system stiff.

use super::{Stepping, Stiffness, StiffnessTest, Work};
use crate::import::host::HostError;
use crate::master::solver::System;

/// The nodes c_1 .. c_16 (stages 14 to 16: the continuous extension's).
const C: [f64; 16] = [
    0.0,
    0.05260015195876773,
    0.0789002279381516,
    0.1183503419072274,
    0.2816496580927726,
    0.3333333333333333,
    0.25,
    0.3076923076923077,
    0.6512820512820513,
    0.6,
    0.8571428571428571,
    1.0,
    1.0,
    0.1,
    0.2,
    0.7777777777777778,
];
/// Row i of A: the stage i + 1's coefficients a_i1 .. a_ii (rows 13 to 15: the continuous
/// extension's; row 12 is the solution's weights b).
const A: [&[f64]; 16] = [
    &[],
    &[0.05260015195876773],
    &[0.0197250569845379, 0.0591751709536137],
    &[0.02958758547680685, 0.0, 0.08876275643042054],
    &[0.2413651341592667, 0.0, -0.8845494793282861, 0.924834003261792],
    &[0.037037037037037035, 0.0, 0.0, 0.17082860872947386, 0.12546768756682242],
    &[0.037109375, 0.0, 0.0, 0.17025221101954405, 0.06021653898045596, -0.017578125],
    &[
        0.03709200011850479,
        0.0,
        0.0,
        0.17038392571223998,
        0.10726203044637328,
        -0.015319437748624402,
        0.008273789163814023,
    ],
    &[
        0.6241109587160757,
        0.0,
        0.0,
        -3.3608926294469414,
        -0.868219346841726,
        27.59209969944671,
        20.154067550477894,
        -43.48988418106996,
    ],
    &[
        0.47766253643826434,
        0.0,
        0.0,
        -2.4881146199716677,
        -0.590290826836843,
        21.230051448181193,
        15.279233632882423,
        -33.28821096898486,
        -0.020331201708508627,
    ],
    &[
        -0.9371424300859873,
        0.0,
        0.0,
        5.186372428844064,
        1.0914373489967295,
        -8.149787010746927,
        -18.52006565999696,
        22.739487099350505,
        2.4936055526796523,
        -3.0467644718982196,
    ],
    &[
        2.273310147516538,
        0.0,
        0.0,
        -10.53449546673725,
        -2.0008720582248625,
        -17.9589318631188,
        27.94888452941996,
        -2.8589982771350235,
        -8.87285693353063,
        12.360567175794303,
        0.6433927460157636,
    ],
    &[
        0.054293734116568765,
        0.0,
        0.0,
        0.0,
        0.0,
        4.450312892752409,
        1.8915178993145003,
        -5.801203960010585,
        0.3111643669578199,
        -0.1521609496625161,
        0.20136540080403034,
        0.04471061572777259,
    ],
    &[
        0.056167502283047954,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.25350021021662483,
        -0.2462390374708025,
        -0.12419142326381637,
        0.15329179827876568,
        0.00820105229563469,
        0.007567897660545699,
        -0.008298,
    ],
    &[
        0.03183464816350214,
        0.0,
        0.0,
        0.0,
        0.0,
        0.028300909672366776,
        0.053541988307438566,
        -0.05492374857139099,
        0.0,
        0.0,
        -0.00010834732869724932,
        0.0003825710908356584,
        -0.00034046500868740456,
        0.1413124436746325,
    ],
    &[
        -0.42889630158379194,
        0.0,
        0.0,
        0.0,
        0.0,
        -4.697621415361164,
        7.683421196062599,
        4.06898981839711,
        0.3567271874552811,
        0.0,
        0.0,
        0.0,
        -0.0013990241651590145,
        2.9475147891527724,
        -9.15095847217987,
    ],
];
/// The weights of the 5th-order error estimate (over k_1 .. k_13).
const E5: [f64; 13] = [
    0.01312004499419488,
    0.0,
    0.0,
    0.0,
    0.0,
    -1.2251564463762044,
    -0.4957589496572502,
    1.6643771824549864,
    -0.35032884874997366,
    0.3341791187130175,
    0.08192320648511571,
    -0.022355307863886294,
    0.0,
];
/// The weights of the 3rd-order error estimate: b less the 3rd-order weights.
const E3: [f64; 13] = [
    -0.18980075407240762,
    0.0,
    0.0,
    0.0,
    0.0,
    4.450312892752409,
    1.8915178993145003,
    -5.801203960010585,
    -0.4226823213237919,
    -0.1521609496625161,
    0.20136540080403034,
    0.02265179219836082,
    0.0,
];
/// The continuous extension's weights of the powers 4 to 7 (over k_1 .. k_16).
const D: [[f64; 16]; 4] = [
    [
        -8.428938276109013,
        0.0,
        0.0,
        0.0,
        0.0,
        0.5667149535193777,
        -3.0689499459498917,
        2.38466765651207,
        2.117034582445028,
        -0.871391583777973,
        2.2404374302607883,
        0.6315787787694688,
        -0.08899033645133331,
        18.148505520854727,
        -9.194632392478356,
        -4.436036387594894,
    ],
    [
        10.427508642579134,
        0.0,
        0.0,
        0.0,
        0.0,
        242.28349177525817,
        165.20045171727028,
        -374.5467547226902,
        -22.113666853125306,
        7.733432668472264,
        -30.674084731089398,
        -9.332130526430229,
        15.697238121770845,
        -31.139403219565178,
        -9.35292435884448,
        35.81684148639408,
    ],
    [
        19.985053242002433,
        0.0,
        0.0,
        0.0,
        0.0,
        -387.0373087493518,
        -189.17813819516758,
        527.8081592054236,
        -11.57390253995963,
        6.8812326946963,
        -1.0006050966910838,
        0.7777137798053443,
        -2.778205752353508,
        -60.19669523126412,
        84.32040550667716,
        11.99229113618279,
    ],
    [
        -25.69393346270375,
        0.0,
        0.0,
        0.0,
        0.0,
        -154.18974869023643,
        -231.5293791760455,
        357.6391179106141,
        93.40532418362432,
        -37.45832313645163,
        104.0996495089623,
        29.8402934266605,
        -43.53345659001114,
        96.32455395918828,
        -39.17726167561544,
        -149.72683625798564,
    ],
];

/// The stability boundary along the negative axis, for the stiffness test
/// ([`StiffnessTest`]).
const STIFF_H_LAMBDA: f64 = 6.1;

/// The method's stages, continuous extension and stiffness count.
pub(super) struct Dop853 {
    k: [Vec<f64>; 16],
    /// The stage points in turn; after a step x_12 (for the stiffness test).
    stage: Vec<f64>,
    x1: Vec<f64>,
    /// F_1 .. F_7 of the continuous extension over the last accepted step, once made.
    f: [Vec<f64>; 7],
    /// The last accepted step, and whether its extension is made.
    h_last: f64,
    dense: bool,
    stiffness: StiffnessTest,
}

impl Dop853 {
    pub(super) fn new(n: usize) -> Self {
        let v = || vec![0.0; n];
        Dop853 {
            k: std::array::from_fn(|_| v()),
            stage: v(),
            x1: v(),
            f: std::array::from_fn(|_| v()),
            h_last: 0.0,
            dense: false,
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
        self.dense = false;
        loop {
            let (step, last) = super::trial(t, *h, h_max)?;
            for i in 1..12 {
                super::combine(&self.k, A[i], x, step, &mut self.stage);
                system.derivatives(t + C[i] * step, &self.stage, &mut self.k[i])?;
            }
            super::combine(&self.k, A[12], x, step, &mut self.x1);
            let t1 = if last { t + h_max } else { t + step };
            system.derivatives(t1, &self.x1, &mut self.k[12])?;
            work.evaluations += 12;
            scale.update(x, &self.x1);
            let (mut s5, mut s3) = (0.0, 0.0);
            for m in 0..n {
                let (mut e5, mut e3) = (0.0, 0.0);
                for j in 0..13 {
                    e5 += E5[j] * self.k[j][m];
                    e3 += E3[j] * self.k[j][m];
                }
                s5 += (e5 / scale.get(m)).powi(2);
                s3 += (e3 / scale.get(m)).powi(2);
            }
            let err =
                if s5 == 0.0 && s3 == 0.0 { 0.0 } else { step * s5 / ((s5 + 0.01 * s3) * n as f64).sqrt() };
            if err <= 1.0 {
                let mut fac = if err == 0.0 { 10.0 } else { (0.9 * err.powf(-0.125)).clamp(0.2, 10.0) };
                if rejected {
                    fac = fac.min(1.0);
                }
                work.steps += 1;
                let stiffness = self.stiffness.record(
                    step,
                    (&self.k[12], &self.k[11]),
                    (&self.x1, &self.stage),
                    STIFF_H_LAMBDA,
                );
                self.h_last = step;
                x.copy_from_slice(&self.x1);
                f.copy_from_slice(&self.k[12]);
                // A step cut to land on the stop time says little about the next one.
                *h = if last { (step * fac).max(*h) } else { step * fac };
                return Ok((step, stiffness));
            }
            work.rejected += 1;
            rejected = true;
            *h = step * (0.9 * err.powf(-0.125)).max(0.2);
        }
    }

    /// Makes the continuous extension of the last accepted step from (t0, x0) to x1 (its
    /// three extra stages), unless it is made.
    pub(super) fn prepare(
        &mut self,
        system: &mut dyn System,
        t0: f64,
        x0: &[f64],
        work: &mut Work,
    ) -> Result<(), HostError> {
        if self.dense {
            return Ok(());
        }
        let h = self.h_last;
        for s in 13..16 {
            super::combine(&self.k, A[s], x0, h, &mut self.stage);
            system.derivatives(t0 + C[s] * h, &self.stage, &mut self.k[s])?;
        }
        work.evaluations += 3;
        for m in 0..x0.len() {
            let dy = self.x1[m] - x0[m];
            self.f[0][m] = dy;
            self.f[1][m] = h * self.k[0][m] - dy;
            self.f[2][m] = 2.0 * dy - h * (self.k[12][m] + self.k[0][m]);
            for (r, d) in D.iter().enumerate() {
                let mut s = 0.0;
                for (j, dj) in d.iter().enumerate() {
                    s += dj * self.k[j][m];
                }
                self.f[3 + r][m] = h * s;
            }
        }
        self.dense = true;
        Ok(())
    }

    /// The continuous extension at theta in [0, 1] of the last accepted step from `x0`
    /// ([`Dop853::prepare`] first).
    pub(super) fn interpolate(&self, x0: &[f64], theta: f64, out: &mut [f64]) {
        for (m, o) in out.iter_mut().enumerate() {
            let mut y = 0.0;
            for (i, f) in self.f.iter().rev().enumerate() {
                y += f[m];
                y *= if i % 2 == 0 { theta } else { 1.0 - theta };
            }
            *o = x0[m] + y;
        }
    }
}
