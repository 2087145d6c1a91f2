//! SUNDIALS CVODE (vendored by `sundials-sys`, built with cmake) behind [`Solver`]:
//! variable-order, variable-step BDF (orders 1 to 5, stiff-capable) with a Newton
//! iteration on a dense difference-quotient Jacobian, local error control to
//! `rtol |x_i| + atol nominal_i`, and root finding on the event indicators (CVodeRootInit).
//! Each [`Solver::step`] is one `CVode(..., CV_ONE_STEP)` call with the stop time set
//! (CVodeSetStopTime), so the master sees every accepted step (completedIntegratorStep)
//! and never a point past the communication point or the next time event.
//!
//! The callbacks reach the [`System`] through CVODE's user data: a pointer, valid for the
//! duration of one `CVode` call, to the system and a slot for its error.

#![allow(unsafe_code)] // calls the SUNDIALS C library: every unsafe block states its SAFETY argument

use super::{Reached, Solver, System, Tolerances};
use crate::import::host::HostError;
use std::os::raw::{c_int, c_void};
use sundials_sys::*;

/// The method's name.
pub const NAME: &str = "CVODE BDF";

/// One CVODE integrator with its vectors, matrix and linear solver.
pub struct Cvode {
    ctx: SUNContext,
    mem: *mut c_void,
    y: N_Vector,
    abstol: N_Vector,
    matrix: SUNMatrix,
    linear: SUNLinearSolver,
    nx: usize,
    nz: usize,
    /// Whether CVodeInit has run (after that, restarts are CVodeReInit).
    started: bool,
    tolerances: Tolerances,
    /// Scratch for CVodeGetRootInfo.
    roots: Vec<c_int>,
}

/// What the callbacks see during one `CVode` call.
struct Call<'a> {
    system: &'a mut dyn System,
    nx: usize,
    nz: usize,
    error: Option<HostError>,
}

fn flag_name(flag: c_int) -> &'static str {
    match flag {
        CV_TOO_MUCH_WORK => "CV_TOO_MUCH_WORK (too many steps before the stop time)",
        CV_TOO_MUCH_ACC => "CV_TOO_MUCH_ACC (the tolerances cannot be met in double precision)",
        CV_ERR_FAILURE => "CV_ERR_FAILURE (repeated error test failures)",
        CV_CONV_FAILURE => "CV_CONV_FAILURE (repeated Newton convergence failures)",
        CV_RHSFUNC_FAIL => "CV_RHSFUNC_FAIL (the derivatives failed)",
        CV_FIRST_RHSFUNC_ERR => "CV_FIRST_RHSFUNC_ERR (the first derivatives failed)",
        CV_REPTD_RHSFUNC_ERR => "CV_REPTD_RHSFUNC_ERR",
        CV_UNREC_RHSFUNC_ERR => "CV_UNREC_RHSFUNC_ERR",
        CV_RTFUNC_FAIL => "CV_RTFUNC_FAIL (the event indicators failed)",
        CV_ILL_INPUT => "CV_ILL_INPUT",
        CV_TOO_CLOSE => "CV_TOO_CLOSE (stop time too close to the start)",
        _ => "a CVODE error",
    }
}

impl Cvode {
    /// An integrator for `nx` states (at least 1) and `nz` event indicators.
    pub fn new(nx: usize, nz: usize, tolerances: Tolerances) -> Result<Self, HostError> {
        let fail = |what: &str| HostError(format!("{NAME}: {what} failed"));
        if nx == 0 {
            return Err(HostError(format!("{NAME}: no continuous states to integrate")));
        }
        let mut ctx: SUNContext = std::ptr::null_mut();
        // SAFETY: `ctx` is a valid out-pointer; SUN_COMM_NULL: no MPI.
        if unsafe { SUNContext_Create(SUN_COMM_NULL, &mut ctx) } != 0 || ctx.is_null() {
            return Err(fail("SUNContext_Create"));
        }
        // The flags returned by each call are reported by this type; CVODE's own printing
        // of errors to stderr is switched off.
        // SAFETY: a live context.
        unsafe { SUNContext_ClearErrHandlers(ctx) };
        let n = nx as sunindextype;
        // SAFETY: a live context; each result is checked before use and freed in Drop.
        let (y, abstol, matrix, mem) = unsafe {
            (
                N_VNew_Serial(n, ctx),
                N_VNew_Serial(n, ctx),
                SUNDenseMatrix(n, n, ctx),
                CVodeCreate(CV_BDF, ctx),
            )
        };
        let linear = if y.is_null() || matrix.is_null() {
            std::ptr::null_mut()
        } else {
            // SAFETY: `y` and `matrix` are live (not NULL), of the context `ctx`.
            unsafe { SUNLinSol_Dense(y, matrix, ctx) }
        };
        let me = Cvode {
            ctx,
            mem,
            y,
            abstol,
            matrix,
            linear,
            nx,
            nz,
            started: false,
            tolerances,
            roots: vec![0; nz],
        };
        if me.y.is_null()
            || me.abstol.is_null()
            || me.matrix.is_null()
            || me.linear.is_null()
            || me.mem.is_null()
        {
            return Err(fail("allocating the integrator"));
        }
        Ok(me)
    }

    fn check(&self, what: &str, flag: c_int) -> Result<(), HostError> {
        if flag < 0 {
            Err(HostError(format!("{NAME}: {what} returned {flag}, {}", flag_name(flag))))
        } else {
            Ok(())
        }
    }

    fn state(&mut self) -> &mut [f64] {
        // SAFETY: `y` is a live serial vector of `nx` values owned by this integrator; the
        // slice is used only while no CVODE call runs.
        unsafe { std::slice::from_raw_parts_mut(N_VGetArrayPointer(self.y), self.nx) }
    }
}

unsafe extern "C" fn rhs(t: f64, y: N_Vector, ydot: N_Vector, data: *mut c_void) -> c_int {
    // SAFETY: `data` is the `Call` of the running `CVode` call (see `step`).
    let call = unsafe { &mut *(data as *mut Call<'_>) };
    // SAFETY: CVODE passes serial vectors of the `nx` values it was created with.
    let (x, dx) = unsafe {
        (
            std::slice::from_raw_parts(N_VGetArrayPointer(y), call.nx),
            std::slice::from_raw_parts_mut(N_VGetArrayPointer(ydot), call.nx),
        )
    };
    match call.system.derivatives(t, x, dx) {
        Ok(()) if dx.iter().all(|v| v.is_finite()) => 0,
        Ok(()) => {
            call.error = Some(HostError(format!("at t = {t} s the derivatives {dx:?} are not finite")));
            -1
        }
        Err(e) => {
            call.error = Some(e);
            -1
        }
    }
}

unsafe extern "C" fn roots(t: f64, y: N_Vector, gout: *mut f64, data: *mut c_void) -> c_int {
    // SAFETY: `data` is the `Call` of the running `CVode` call (see `step`).
    let call = unsafe { &mut *(data as *mut Call<'_>) };
    // SAFETY: `y` holds `nx` values; `gout` has room for the `nz` indicators CVodeRootInit
    // was given.
    let (x, z) = unsafe {
        (
            std::slice::from_raw_parts(N_VGetArrayPointer(y), call.nx),
            std::slice::from_raw_parts_mut(gout, call.nz),
        )
    };
    match call.system.indicators(t, x, z) {
        Ok(()) => 0,
        Err(e) => {
            call.error = Some(e);
            -1
        }
    }
}

impl Solver for Cvode {
    fn name(&self) -> &'static str {
        NAME
    }

    fn reset(&mut self, t: f64, x: &[f64], nominal: &[f64]) -> Result<(), HostError> {
        assert_eq!(x.len(), self.nx);
        self.state().copy_from_slice(x);
        // SAFETY: `abstol` is a live vector of `nx` values owned by this integrator.
        let atol = unsafe { std::slice::from_raw_parts_mut(N_VGetArrayPointer(self.abstol), self.nx) };
        for (a, n) in atol.iter_mut().zip(nominal.iter().chain(std::iter::repeat(&1.0))) {
            *a = self.tolerances.atol * if n.is_finite() && *n > 0.0 { *n } else { 1.0 };
        }
        let mem = self.mem;
        if !self.started {
            // SAFETY: a live CVODE memory block; `y`, `abstol`, `matrix` and `linear` are its
            // live vectors and solver, which outlive it (freed after it in Drop).
            unsafe {
                self.check("CVodeInit", CVodeInit(mem, Some(rhs), t, self.y))?;
                self.check("CVodeSetLinearSolver", CVodeSetLinearSolver(mem, self.linear, self.matrix))?;
                self.check("CVodeSetMaxNumSteps", CVodeSetMaxNumSteps(mem, 100_000))?;
                if self.nz > 0 {
                    self.check("CVodeRootInit", CVodeRootInit(mem, self.nz as c_int, Some(roots)))?;
                    self.check("CVodeSetNoInactiveRootWarn", CVodeSetNoInactiveRootWarn(mem))?;
                }
            }
            self.started = true;
        } else {
            // SAFETY: a live, initialised CVODE memory block and its own state vector.
            self.check("CVodeReInit", unsafe { CVodeReInit(mem, t, self.y) })?;
        }
        // SAFETY: a live CVODE memory block and its own tolerance vector.
        self.check("CVodeSVtolerances", unsafe { CVodeSVtolerances(mem, self.tolerances.rtol, self.abstol) })
    }

    fn step(&mut self, system: &mut dyn System, stop: f64, x: &mut [f64]) -> Result<Reached, HostError> {
        let mut call = Call { system, nx: self.nx, nz: self.nz, error: None };
        let mut t = 0.0;
        // SAFETY: a live, initialised CVODE memory block; `call` outlives the CVode call
        // that the callbacks run in, and the user data is cleared after it; `t` is a valid
        // out-pointer and `y` the integrator's own vector.
        let flag = unsafe {
            self.check("CVodeSetStopTime", CVodeSetStopTime(self.mem, stop))?;
            CVodeSetUserData(self.mem, &mut call as *mut Call<'_> as *mut c_void);
            let flag = CVode(self.mem, stop, self.y, &mut t, CV_ONE_STEP);
            CVodeSetUserData(self.mem, std::ptr::null_mut());
            flag
        };
        if let Some(e) = call.error {
            return Err(e);
        }
        if flag < 0 {
            return self
                .check(&format!("CVode (towards t = {stop} s)"), flag)
                .map(|_| Reached { t, root: false });
        }
        x.copy_from_slice(self.state());
        let root = flag == CV_ROOT_RETURN;
        if root {
            // SAFETY: `roots` has room for the `nz` flags.
            unsafe { CVodeGetRootInfo(self.mem, self.roots.as_mut_ptr()) };
        }
        Ok(Reached { t: if flag == CV_TSTOP_RETURN { stop } else { t }, root })
    }
}

impl Drop for Cvode {
    fn drop(&mut self) {
        // SAFETY: each object was created by this integrator and is freed once, the CVODE
        // memory first, the context last.
        unsafe {
            if !self.mem.is_null() {
                CVodeFree(&mut self.mem);
            }
            if !self.linear.is_null() {
                SUNLinSolFree(self.linear);
            }
            if !self.matrix.is_null() {
                SUNMatDestroy(self.matrix);
            }
            for v in [self.y, self.abstol] {
                if !v.is_null() {
                    N_VDestroy(v);
                }
            }
            SUNContext_Free(&mut self.ctx);
        }
    }
}
