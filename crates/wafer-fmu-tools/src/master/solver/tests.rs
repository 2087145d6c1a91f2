//! The integrator against closed-form solutions: accuracy at the tolerance, the stop time
//! landed on exactly, roots located, the switch to Radau IIA on a stiff system and its cost,
//! restarts that keep the step size, the Jacobian taken from the system when it gives one.

use super::*;

/// A linear system x' = A x + b(t) given by a closure, with optional indicators.
struct Sys<F: FnMut(f64, &[f64], &mut [f64]), G: FnMut(f64, &[f64], &mut [f64])> {
    f: F,
    g: G,
    jac: Option<Vec<f64>>,
    jacobian_calls: usize,
}

impl<F: FnMut(f64, &[f64], &mut [f64]), G: FnMut(f64, &[f64], &mut [f64])> System for Sys<F, G> {
    fn derivatives(&mut self, t: f64, x: &[f64], dx: &mut [f64]) -> Result<(), HostError> {
        (self.f)(t, x, dx);
        Ok(())
    }
    fn indicators(&mut self, t: f64, x: &[f64], z: &mut [f64]) -> Result<(), HostError> {
        (self.g)(t, x, z);
        Ok(())
    }
    fn jacobian(&mut self, _t: f64, _x: &[f64], jac: &mut [f64]) -> Result<bool, HostError> {
        match &self.jac {
            Some(j) => {
                jac.copy_from_slice(j);
                self.jacobian_calls += 1;
                Ok(true)
            }
            None => Ok(false),
        }
    }
}

fn sys(
    f: impl FnMut(f64, &[f64], &mut [f64]),
) -> Sys<impl FnMut(f64, &[f64], &mut [f64]), impl FnMut(f64, &[f64], &mut [f64])> {
    Sys { f, g: |_: f64, _: &[f64], _: &mut [f64]| {}, jac: None, jacobian_calls: 0 }
}

/// Steps from `t0` to `stop` (no events); returns the state.
fn run_to(s: &mut Integrator, system: &mut dyn System, stop: f64, x: &mut [f64]) -> f64 {
    loop {
        let r = s.step(system, stop, x).unwrap();
        assert!(r.t <= stop);
        if r.t == stop {
            return r.t;
        }
    }
}

#[test]
fn exponential_decay_to_the_tolerance_with_the_explicit_method() {
    let tol = Tolerances::new(1e-10, 1e-12).unwrap();
    let mut s = Integrator::new(1, 0, tol).unwrap();
    let mut system = sys(|_, x, dx| dx[0] = -x[0]);
    let mut x = [1.0];
    s.reset(0.0, &x, &[1.0]).unwrap();
    assert_eq!(run_to(&mut s, &mut system, 2.0, &mut x), 2.0);
    let exact = (-2.0f64).exp();
    // The global error of a few dozen steps, each within rtol |x|.
    assert!((x[0] - exact).abs() < 1e-10 * 10.0 * exact, "{:e}", x[0] - exact);
    assert!(!s.is_implicit());
    assert_eq!(s.work().implicit_steps, 0);
}

#[test]
fn an_oscillator_over_ten_periods() {
    let w = 2.0 * std::f64::consts::PI;
    let mut s = Integrator::new(2, 0, Tolerances::new(1e-11, 1e-13).unwrap()).unwrap();
    let mut system = sys(move |_, x, dx| {
        dx[0] = x[1];
        dx[1] = -w * w * x[0];
    });
    let mut x = [1.0, 0.0];
    s.reset(0.0, &x, &[1.0, 1.0]).unwrap();
    run_to(&mut s, &mut system, 10.0, &mut x);
    assert!((x[0] - 1.0).abs() < 1e-8, "{:e}", x[0] - 1.0);
    assert!((x[1] / w).abs() < 1e-8, "{:e}", x[1] / w);
    assert!(!s.is_implicit(), "the oscillator is not stiff");
}

/// Prothero and Robinson's x' = lambda (x - cos t) - sin t, x(0) = 1: x = cos t for any
/// lambda; with lambda = -1e6 an explicit method would need h < 3.3e-6 s. After a window
/// of Radau IIA the explicit method is tried against it, and loses within the evaluations
/// of that window.
#[test]
fn a_stiff_system_goes_over_to_radau_and_stays_accurate() {
    let lambda = -1e6;
    let mut s = Integrator::new(1, 0, Tolerances::new(1e-10, 1e-12).unwrap()).unwrap();
    let mut system = sys(move |t, x, dx| dx[0] = lambda * (x[0] - t.cos()) - t.sin());
    let mut x = [1.0];
    s.reset(0.0, &x, &[1.0]).unwrap();
    let mut worst = 0.0f64;
    let mut radau_window = None;
    for k in 1..=300 {
        let stop = 0.1 * k as f64;
        run_to(&mut s, &mut system, stop, &mut x);
        worst = worst.max((x[0] - stop.cos()).abs());
        if !s.is_implicit() && radau_window.is_none() && k > 1 {
            radau_window = Some(s.work());
        }
    }
    let w = s.work();
    assert!(s.is_implicit());
    assert!(worst < 1e-9, "{worst:e}");
    // 30 s at the explicit method's stability limit would be 9e6 steps.
    assert!(w.steps < 20_000, "{w:?}");
    assert!(w.implicit_steps > w.steps / 2, "{w:?}");
    // The try of the explicit method: it began after about 100 landings of Radau IIA and
    // cost less than 100 landings of it more.
    let at_try = radau_window.expect("the explicit method was tried again");
    assert!(w.steps > w.implicit_steps, "{w:?}");
    let explicit_evaluations = 6 * (w.steps - w.implicit_steps);
    assert!(explicit_evaluations < 2 * at_try.evaluations, "{at_try:?} {w:?}");
}

#[test]
fn the_jacobian_comes_from_the_system_when_it_gives_one() {
    // x' = A x, a stiff pair: eigenvalues -1 and -1e5.
    let a = [-1.0, 0.0, 1.0, -1e5];
    let make = |jac| Sys {
        f: move |_: f64, x: &[f64], dx: &mut [f64]| {
            dx[0] = a[0] * x[0] + a[1] * x[1];
            dx[1] = a[2] * x[0] + a[3] * x[1];
        },
        g: |_: f64, _: &[f64], _: &mut [f64]| {},
        jac,
        jacobian_calls: 0,
    };
    let tol = Tolerances::new(1e-9, 1e-12).unwrap();
    let mut results = Vec::new();
    for jac in [Some(a.to_vec()), None] {
        let mut system = make(jac);
        let mut s = Integrator::new(2, 0, tol).unwrap();
        let mut x = [1.0, 0.0];
        s.reset(0.0, &x, &[1.0, 1.0]).unwrap();
        run_to(&mut s, &mut system, 5.0, &mut x);
        let exact0 = (-5.0f64).exp();
        // x2 follows x1 / (1e5 - 1) once the fast mode has decayed.
        let exact1 = (exact0 - (-1e5f64 * 5.0).exp()) / (1e5 - 1.0);
        assert!(s.is_implicit());
        assert!((x[0] - exact0).abs() < 1e-9 * 100.0 * exact0, "{:e}", x[0] - exact0);
        assert!((x[1] - exact1).abs() < 1e-8 * exact1.abs(), "{:e}", x[1] - exact1);
        results.push((system.jacobian_calls, s.work()));
    }
    let ((exact_calls, with), (none_calls, without)) = (results[0], results[1]);
    assert!(exact_calls >= 1 && exact_calls as u64 == with.jacobians, "{exact_calls} {with:?}");
    assert_eq!(none_calls, 0);
    // Differences cost 2 evaluations per Jacobian.
    assert!(without.jacobians >= 1 && without.evaluations >= with.evaluations + 2, "{with:?} {without:?}");
}

#[test]
fn a_root_is_located_and_the_step_ends_past_it() {
    // A ball dropped from 1 m: z = height, root at sqrt(2 / g).
    let g = 9.81;
    let mut system = Sys {
        f: move |_: f64, x: &[f64], dx: &mut [f64]| {
            dx[0] = x[1];
            dx[1] = -g;
        },
        g: |_: f64, x: &[f64], z: &mut [f64]| z[0] = x[0],
        jac: None,
        jacobian_calls: 0,
    };
    let mut s = Integrator::new(2, 1, Tolerances::default()).unwrap();
    let mut x = [1.0, 0.0];
    s.reset(0.0, &x, &[1.0, 1.0]).unwrap();
    let root = loop {
        let r = s.step(&mut system, 2.0, &mut x).unwrap();
        assert!(r.t < 2.0, "no root found");
        if r.root {
            break r.t;
        }
    };
    let exact = (2.0 / g).sqrt();
    assert!((root - exact).abs() < 1e-12, "{:e}", root - exact);
    // The state is on the far side of the root (the sign has changed) and on the parabola.
    assert!(x[0] <= 0.0 && x[0] > -1e-12, "{:e}", x[0]);
    assert!((x[1] + g * root).abs() < 1e-11, "{:e}", x[1] + g * root);
    // Restarted after the event at the floor with the velocity reversed (as a bouncing
    // ball's event handler does), it goes back up: an indicator that starts at zero is
    // not a crossing.
    x[0] = 0.0;
    x[1] = -x[1];
    s.reset(root, &x, &[1.0, 1.0]).unwrap();
    let r = s.step(&mut system, root + 0.1, &mut x).unwrap();
    assert!(!r.root && x[0] > 0.0, "{r:?} {x:?}");
}

#[test]
fn restarts_keep_the_step_size() {
    // x' = -x + u with u changing at every 1 ms, as the controller's current does.
    let tol = Tolerances::default();
    let mut s = Integrator::new(1, 0, tol).unwrap();
    let u = std::cell::Cell::new(0.0);
    let mut system = sys(|_, x, dx| dx[0] = -x[0] + u.get());
    let mut x = [0.0];
    s.reset(0.0, &x, &[1.0]).unwrap();
    // Exact: x(t_n + h) = u + (x(t_n) - u) e^-h.
    let mut exact = 0.0f64;
    let h = 1e-3;
    for n in 0..1000 {
        let t = n as f64 * h;
        u.set((t * 7.0).sin());
        s.reset(t, &x, &[1.0]).unwrap();
        let before = s.work();
        run_to(&mut s, &mut system, (n + 1) as f64 * h, &mut x);
        let w = s.work();
        if n > 0 {
            // The step size of the interval before: one step, one first stage and six more.
            assert_eq!(w.steps - before.steps, 1, "interval {n}");
            assert_eq!(w.evaluations - before.evaluations, 7, "interval {n}");
        }
        exact = u.get() + (exact - u.get()) * (-h).exp();
    }
    assert!((x[0] - exact).abs() < 1e-12, "{:e}", x[0] - exact);
    let w = s.work();
    assert_eq!(w.restarts, 1000, "a reset before the loop, then one per interval");
    assert_eq!(w.rejected, 0, "{w:?}");
}

#[test]
fn bad_input_is_refused_with_a_message() {
    assert!(Integrator::new(0, 0, Tolerances::default()).is_err());
    let mut s = Integrator::new(1, 0, Tolerances::default()).unwrap();
    let e = s.reset(0.0, &[1.0, 2.0], &[1.0]).unwrap_err();
    assert!(e.0.contains("2 states given to an integrator of 1"), "{e}");
    s.reset(1.0, &[1.0], &[1.0]).unwrap();
    let mut system = sys(|_, x, dx| dx[0] = x[0]);
    let mut x = [0.0];
    let e = s.step(&mut system, 1.0, &mut x).unwrap_err();
    assert!(e.0.contains("the stop time 1 s is not after the time reached, 1 s"), "{e}");
    // Derivatives that blow up: an error, not a panic or an endless loop.
    let mut blow = sys(|_, x, dx| dx[0] = if x[0] > 2.0 { f64::NAN } else { x[0] * x[0] * 1e3 });
    let mut x = [1.0];
    s.reset(0.0, &x, &[1.0]).unwrap();
    let mut failed = None;
    for _ in 0..100_000 {
        match s.step(&mut blow, 1.0, &mut x) {
            Ok(r) if r.t < 1.0 => continue,
            Ok(r) => panic!("reached {r:?} with {x:?}"),
            Err(e) => {
                failed = Some(e);
                break;
            }
        }
    }
    let e = failed.expect("the blow-up is reported");
    assert!(e.0.contains("DOPRI5 / DOP853 / Radau IIA"), "{e}");
}

/// A lightly damped 1.5 kHz mode at a tight tolerance, stopped at every 1 ms: DOPRI5 takes
/// hundreds of evaluations per interval, so the run goes on with DOP853; the solution and
/// the roots located on DOP853's continuous extension are those of the closed form
/// x(t) = e^(-zeta w t) (cos(w_d t) + a sin(w_d t)), a = zeta w / w_d, whose zeros are
/// t_k = (pi - atan(1 / a) + k pi) / w_d.
#[test]
fn a_lightly_damped_mode_goes_over_to_dop853_and_its_roots_are_exact() {
    let (w, zeta): (f64, f64) = (2.0 * std::f64::consts::PI * 1500.0, 0.002);
    let wd = w * (1.0 - zeta * zeta).sqrt();
    let a = zeta * w / wd;
    let exact = |t: f64| (-zeta * w * t).exp() * ((wd * t).cos() + a * (wd * t).sin());
    let mut system = Sys {
        f: move |_: f64, x: &[f64], dx: &mut [f64]| {
            dx[0] = x[1];
            dx[1] = -w * w * x[0] - 2.0 * zeta * w * x[1];
        },
        g: |_: f64, x: &[f64], z: &mut [f64]| z[0] = x[0],
        jac: None,
        jacobian_calls: 0,
    };
    let mut s = Integrator::new(2, 1, Tolerances::new(1e-10, 1e-14).unwrap()).unwrap();
    let mut x = [1.0, 0.0];
    s.reset(0.0, &x, &[1.0, 1e3]).unwrap();
    let (mut worst_x, mut worst_root, mut roots_dop853) = (0.0f64, 0.0f64, 0);
    let mut first_window = Work::default();
    for n in 1..=400 {
        let stop = n as f64 * 1e-3;
        loop {
            let r = s.step(&mut system, stop, &mut x).unwrap();
            if r.root {
                let k = ((wd * r.t - std::f64::consts::PI + (1.0 / a).atan()) / std::f64::consts::PI).round();
                let t_k = (std::f64::consts::PI - (1.0 / a).atan() + k * std::f64::consts::PI) / wd;
                if s.work().dop853_steps > 0 {
                    worst_root = worst_root.max((r.t - t_k).abs());
                    roots_dop853 += 1;
                }
                s.reset(r.t, &x, &[1.0, 1e3]).unwrap();
            }
            if r.t == stop {
                break;
            }
        }
        worst_x = worst_x.max((x[0] - exact(stop)).abs());
        if n == 100 {
            first_window = s.work();
        }
    }
    let work = s.work();
    assert!(first_window.dop853_steps == 0 && work.dop853_steps > 0, "{first_window:?} {work:?}");
    assert!(!s.is_implicit(), "{work:?}");
    assert!(roots_dop853 > 100, "{roots_dop853} roots after the switch");
    // Per communication interval, DOP853's evaluations against DOPRI5's in the first 100.
    let (before, after) = (
        first_window.evaluations as f64 / 100.0,
        (work.evaluations - first_window.evaluations) as f64 / 300.0,
    );
    println!("evaluations per interval: DOPRI5 {before}, then {after}; position within {worst_x:e}, roots within {worst_root:e} s; {work:?}");
    assert!(after < 0.7 * before, "{after} evaluations per interval after the first 100, {before} in them");
    // 400 ms of 600 periods at rtol 1e-10: the global error of some 10^4 steps (measured
    // 1.6e-9 of an amplitude of 1).
    assert!(worst_x < 1e-8, "{worst_x:e}");
    assert!(worst_root < 1e-12, "{worst_root:e} s");
}

/// A carriage behind a 30 us amplifier lag with a lightly damped 1.5 kHz mode (the
/// StiffStage test plant's equations, x = [x1, v1, x2, v2, F]), its input held for 50 ms
/// at a time and the integrator restarted at every 1 ms as the master does: between the
/// jumps the modes decay, the explicit steps reach the lag's stability limit, the
/// stiffness test fires and Radau IIA, cheaper there, takes over; after a jump the
/// transients bound every method's steps by accuracy, Radau IIA's window costs more than
/// twice the explicit method's and the explicit method comes back. Against the exact
/// solution of each interval (the matrix exponential of the augmented system).
#[test]
fn a_mildly_stiff_plant_goes_between_explicit_and_implicit_by_cost() {
    use nalgebra::{SMatrix, SVector};
    let (m1, m2, c, kf, tau) = (9.5, 0.5, 14.196, 33.2554, 30e-6);
    let w = 2.0 * std::f64::consts::PI * 1500.0;
    let mu = m1 * m2 / (m1 + m2);
    let (k, d) = (mu * w * w, 2.0 * 0.03 * w * mu);
    // x' = A x + b u, u the current command [A].
    #[rustfmt::skip]
    let a = SMatrix::<f64, 5, 5>::from_row_slice(&[
        0.0, 1.0, 0.0, 0.0, 0.0,
        -k / m1, -(c + d) / m1, k / m1, d / m1, 1.0 / m1,
        0.0, 0.0, 0.0, 1.0, 0.0,
        k / m2, d / m2, -k / m2, -d / m2, 0.0,
        0.0, 0.0, 0.0, 0.0, -1.0 / tau,
    ]);
    let b = SVector::<f64, 5>::new(0.0, 0.0, 0.0, 0.0, kf / tau);
    let h = 1e-3;
    // exp([[A, b], [0, 0]] h) by scaling and squaring: the interval's transition.
    let mut m = SMatrix::<f64, 6, 6>::zeros();
    m.fixed_view_mut::<5, 5>(0, 0).copy_from(&(a * h));
    m.fixed_view_mut::<5, 1>(0, 5).copy_from(&(b * h));
    let m = m / 1024.0;
    let (mut e, mut term) = (SMatrix::<f64, 6, 6>::identity(), SMatrix::<f64, 6, 6>::identity());
    for j in 1..=24 {
        term = term * m / j as f64;
        e += term;
    }
    for _ in 0..10 {
        e = e * e;
    }
    let u = std::cell::Cell::new(0.0);
    let mut system = sys(|_, x, dx| {
        let dxv = a * SVector::<f64, 5>::from_column_slice(x) + b * u.get();
        dx.copy_from_slice(dxv.as_slice());
    });
    let nominal = [1e-3, 1e-2, 1e-3, 1e-2, 1.0];
    let mut s = Integrator::new(5, 0, Tolerances::new(1e-10, 1e-13).unwrap()).unwrap();
    let mut x = [0.0; 5];
    let mut exact = SVector::<f64, 6>::zeros();
    let mut worst: f64 = 0.0;
    for n in 0..1200 {
        let t = n as f64 * h;
        // A smooth command, held over each interval.
        u.set(2.0 * (2.0 * std::f64::consts::PI * 3.0 * (t / 0.05).floor() * 0.05).sin());
        s.reset(t, &x, &nominal).unwrap();
        run_to(&mut s, &mut system, (n + 1) as f64 * h, &mut x);
        exact[5] = u.get();
        exact = e * exact;
        worst = worst.max((x[0] - exact[0]).abs());
    }
    let w = s.work();
    // The run's end is the largest excursion (0.19 m): within 1e-9 of it.
    assert!(worst < 2e-10, "carriage position within {worst:e} m of the exact solution");
    assert!(w.implicit_steps * 10 > w.steps, "Radau IIA between the jumps: {w:?}");
    assert!(w.dop853_steps * 3 > w.steps, "DOP853 after them: {w:?}");
}
