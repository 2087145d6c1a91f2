//! Shared helpers of the FMI 3.0 C-API tests: the built cdylib opened with libloading and
//! driven through raw `extern "C"` function pointers with the signatures of
//! `fmi3FunctionTypes.h`, as an FMI 3.0 importer calls it.

#![allow(dead_code, non_snake_case, clippy::missing_safety_doc, clippy::type_complexity)]

#[path = "../common/cdylib.rs"]
mod cdylib;

use libloading::Library;
use std::ffi::{c_void, CStr, CString};
use std::os::raw::{c_char, c_int};
use std::path::{Path, PathBuf};
use std::ptr;
use std::sync::{Mutex, OnceLock};

pub use wafer_fmu::description::{fmi3_vr, ModelMeta};
pub use wafer_fmu::fmi3::types::fmi3Status::{self, *};
pub use wafer_fmu::fmi3::types::*;

type I = fmi3Instance;
type Vr = fmi3ValueReference;
type B = fmi3Boolean;
type S = fmi3Status;

macro_rules! api3 {
    ($($name:ident: fn($($arg:ty),*) $(-> $ret:ty)?;)*) => {
        /// Every function of `fmi3Functions.h`.
        pub struct Api3 {
            $(pub $name: unsafe extern "C" fn($($arg),*) $(-> $ret)?,)*
            pub lib: Library,
        }

        /// The names of every function of `fmi3Functions.h`.
        pub const FUNCTIONS3: &[&str] = &[$(concat!("fmi3", stringify!($name))),*];

        impl Api3 {
            pub fn load(path: &Path) -> Api3 {
                // SAFETY: loading the crate's own cdylib.
                let lib = unsafe { Library::new(path) }
                    .unwrap_or_else(|e| panic!("cannot dlopen {}: {e}", path.display()));
                // SAFETY: each symbol is looked up with its fmi3FunctionTypes.h signature.
                unsafe {
                    Api3 {
                        $($name: *lib
                            .get::<unsafe extern "C" fn($($arg),*) $(-> $ret)?>(
                                concat!("fmi3", stringify!($name), "\0").as_bytes(),
                            )
                            .unwrap_or_else(|e| panic!("missing fmi3{}: {e}", stringify!($name))),)*
                        lib,
                    }
                }
            }
        }
    };
}

api3! {
    GetVersion: fn() -> *const c_char;
    SetDebugLogging: fn(I, B, usize, *const fmi3String) -> S;
    InstantiateModelExchange: fn(fmi3String, fmi3String, fmi3String, B, B, *mut c_void, fmi3LogMessageCallback) -> I;
    InstantiateCoSimulation: fn(fmi3String, fmi3String, fmi3String, B, B, B, B, *const Vr, usize, *mut c_void, fmi3LogMessageCallback, fmi3IntermediateUpdateCallback) -> I;
    InstantiateScheduledExecution: fn(fmi3String, fmi3String, fmi3String, B, B, *mut c_void, fmi3LogMessageCallback, fmi3ClockUpdateCallback, fmi3PreemptionCallback, fmi3PreemptionCallback) -> I;
    FreeInstance: fn(I);
    EnterInitializationMode: fn(I, B, f64, f64, B, f64) -> S;
    ExitInitializationMode: fn(I) -> S;
    EnterEventMode: fn(I) -> S;
    Terminate: fn(I) -> S;
    Reset: fn(I) -> S;
    GetFloat32: fn(I, *const Vr, usize, *mut f32, usize) -> S;
    GetFloat64: fn(I, *const Vr, usize, *mut f64, usize) -> S;
    GetInt8: fn(I, *const Vr, usize, *mut i8, usize) -> S;
    GetUInt8: fn(I, *const Vr, usize, *mut u8, usize) -> S;
    GetInt16: fn(I, *const Vr, usize, *mut i16, usize) -> S;
    GetUInt16: fn(I, *const Vr, usize, *mut u16, usize) -> S;
    GetInt32: fn(I, *const Vr, usize, *mut i32, usize) -> S;
    GetUInt32: fn(I, *const Vr, usize, *mut u32, usize) -> S;
    GetInt64: fn(I, *const Vr, usize, *mut i64, usize) -> S;
    GetUInt64: fn(I, *const Vr, usize, *mut u64, usize) -> S;
    GetBoolean: fn(I, *const Vr, usize, *mut B, usize) -> S;
    GetString: fn(I, *const Vr, usize, *mut fmi3String, usize) -> S;
    GetBinary: fn(I, *const Vr, usize, *mut usize, *mut fmi3Binary, usize) -> S;
    GetClock: fn(I, *const Vr, usize, *mut B) -> S;
    SetFloat32: fn(I, *const Vr, usize, *const f32, usize) -> S;
    SetFloat64: fn(I, *const Vr, usize, *const f64, usize) -> S;
    SetInt8: fn(I, *const Vr, usize, *const i8, usize) -> S;
    SetUInt8: fn(I, *const Vr, usize, *const u8, usize) -> S;
    SetInt16: fn(I, *const Vr, usize, *const i16, usize) -> S;
    SetUInt16: fn(I, *const Vr, usize, *const u16, usize) -> S;
    SetInt32: fn(I, *const Vr, usize, *const i32, usize) -> S;
    SetUInt32: fn(I, *const Vr, usize, *const u32, usize) -> S;
    SetInt64: fn(I, *const Vr, usize, *const i64, usize) -> S;
    SetUInt64: fn(I, *const Vr, usize, *const u64, usize) -> S;
    SetBoolean: fn(I, *const Vr, usize, *const B, usize) -> S;
    SetString: fn(I, *const Vr, usize, *const fmi3String, usize) -> S;
    SetBinary: fn(I, *const Vr, usize, *const usize, *const fmi3Binary, usize) -> S;
    SetClock: fn(I, *const Vr, usize, *const B) -> S;
    GetNumberOfVariableDependencies: fn(I, Vr, *mut usize) -> S;
    GetVariableDependencies: fn(I, Vr, *mut usize, *mut Vr, *mut usize, *mut c_int, usize) -> S;
    GetFMUState: fn(I, *mut fmi3FMUState) -> S;
    SetFMUState: fn(I, fmi3FMUState) -> S;
    FreeFMUState: fn(I, *mut fmi3FMUState) -> S;
    SerializedFMUStateSize: fn(I, fmi3FMUState, *mut usize) -> S;
    SerializeFMUState: fn(I, fmi3FMUState, *mut u8, usize) -> S;
    DeserializeFMUState: fn(I, *const u8, usize, *mut fmi3FMUState) -> S;
    GetDirectionalDerivative: fn(I, *const Vr, usize, *const Vr, usize, *const f64, usize, *mut f64, usize) -> S;
    GetAdjointDerivative: fn(I, *const Vr, usize, *const Vr, usize, *const f64, usize, *mut f64, usize) -> S;
    EnterConfigurationMode: fn(I) -> S;
    ExitConfigurationMode: fn(I) -> S;
    GetIntervalDecimal: fn(I, *const Vr, usize, *mut f64, *mut c_int) -> S;
    GetIntervalFraction: fn(I, *const Vr, usize, *mut u64, *mut u64, *mut c_int) -> S;
    GetShiftDecimal: fn(I, *const Vr, usize, *mut f64) -> S;
    GetShiftFraction: fn(I, *const Vr, usize, *mut u64, *mut u64) -> S;
    SetIntervalDecimal: fn(I, *const Vr, usize, *const f64) -> S;
    SetIntervalFraction: fn(I, *const Vr, usize, *const u64, *const u64) -> S;
    SetShiftDecimal: fn(I, *const Vr, usize, *const f64) -> S;
    SetShiftFraction: fn(I, *const Vr, usize, *const u64, *const u64) -> S;
    EvaluateDiscreteStates: fn(I) -> S;
    UpdateDiscreteStates: fn(I, *mut B, *mut B, *mut B, *mut B, *mut B, *mut f64) -> S;
    EnterContinuousTimeMode: fn(I) -> S;
    CompletedIntegratorStep: fn(I, B, *mut B, *mut B) -> S;
    SetTime: fn(I, f64) -> S;
    SetContinuousStates: fn(I, *const f64, usize) -> S;
    GetContinuousStateDerivatives: fn(I, *mut f64, usize) -> S;
    GetEventIndicators: fn(I, *mut f64, usize) -> S;
    GetContinuousStates: fn(I, *mut f64, usize) -> S;
    GetNominalsOfContinuousStates: fn(I, *mut f64, usize) -> S;
    GetNumberOfEventIndicators: fn(I, *mut usize) -> S;
    GetNumberOfContinuousStates: fn(I, *mut usize) -> S;
    EnterStepMode: fn(I) -> S;
    GetOutputDerivatives: fn(I, *const Vr, usize, *const i32, *mut f64, usize) -> S;
    DoStep: fn(I, f64, f64, B, *mut B, *mut B, *mut B, *mut f64) -> S;
    ActivateModelPartition: fn(I, Vr, f64) -> S;
}

// SAFETY: plain function pointers into a library that is never unloaded while in use.
unsafe impl Sync for Api3 {}
unsafe impl Send for Api3 {}

/// The cdylib the tests open (`cdylib::beside_the_tests`).
pub fn lib_path() -> PathBuf {
    cdylib::beside_the_tests("libwafer_fmu.so")
}

/// The library, opened once per test process.
pub fn api3() -> &'static Api3 {
    static API: OnceLock<Api3> = OnceLock::new();
    API.get_or_init(|| Api3::load(&lib_path()))
}

/// One call of `logMessage`.
#[derive(Debug, Clone)]
pub struct Message3 {
    pub status: c_int,
    pub category: String,
    pub text: String,
}

/// The per-instance sink passed as `instanceEnvironment`.
#[derive(Debug, Default)]
pub struct Log3 {
    pub messages: Mutex<Vec<Message3>>,
}

impl Log3 {
    pub fn take(&self) -> Vec<Message3> {
        std::mem::take(&mut *self.messages.lock().unwrap())
    }

    /// The text of every message, one per line.
    pub fn text(&self) -> String {
        self.messages.lock().unwrap().iter().map(|m| m.text.clone()).collect::<Vec<_>>().join("\n")
    }
}

fn read(p: fmi3String) -> String {
    if p.is_null() {
        "<NULL>".into()
    } else {
        // SAFETY: the FMU passes NUL-terminated strings valid during the call.
        unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
    }
}

pub unsafe extern "C" fn collect_log3(
    env: *mut c_void,
    status: c_int,
    category: fmi3String,
    message: fmi3String,
) {
    if env.is_null() {
        return;
    }
    // SAFETY: env is the `Log3` passed as instanceEnvironment.
    let log = unsafe { &*(env as *const Log3) };
    let m = Message3 { status, category: read(category), text: read(message) };
    if let Ok(mut v) = log.messages.lock() {
        v.push(m);
    }
}

/// An FMI 3.0 Co-Simulation instance with its log.
pub struct Inst3 {
    pub c: fmi3Instance,
    pub log: Box<Log3>,
    pub meta: &'static ModelMeta,
}

impl Inst3 {
    /// Instantiates `meta` without resources (the compiled start values), logging on.
    pub fn new(meta: &'static ModelMeta, name: &str) -> Inst3 {
        Self::with_resources(meta, name, None)
    }

    pub fn with_resources(meta: &'static ModelMeta, name: &str, resources: Option<&Path>) -> Inst3 {
        let api = api3();
        let log = Box::<Log3>::default();
        let n = CString::new(name).unwrap();
        let token = CString::new(meta.guid).unwrap();
        let res = resources.map(|p| CString::new(format!("{}/", p.display())).unwrap());
        // SAFETY: valid strings; the log outlives the instance (freed in Drop first).
        let c = unsafe {
            (api.InstantiateCoSimulation)(
                n.as_ptr(),
                token.as_ptr(),
                res.as_ref().map_or(ptr::null(), |r| r.as_ptr()),
                0,
                1,
                0,
                0,
                ptr::null(),
                0,
                &*log as *const Log3 as *mut c_void,
                Some(collect_log3),
                None,
            )
        };
        assert!(!c.is_null(), "fmi3InstantiateCoSimulation failed: {}", log.text());
        Inst3 { c, log, meta }
    }

    /// Instantiates `meta` for its clocks: Co-Simulation with `eventModeUsed = true`, or
    /// Scheduled Execution when `scheduled`; `None` (with the log) when refused.
    pub fn try_clocked(meta: &'static ModelMeta, name: &str, scheduled: bool) -> Result<Inst3, String> {
        let api = api3();
        let log = Box::<Log3>::default();
        let n = CString::new(name).unwrap();
        let token = CString::new(meta.guid).unwrap();
        let env = &*log as *const Log3 as *mut c_void;
        // SAFETY: valid strings; the log outlives the instance (freed in Drop first).
        let c = unsafe {
            if scheduled {
                (api.InstantiateScheduledExecution)(
                    n.as_ptr(),
                    token.as_ptr(),
                    ptr::null(),
                    0,
                    1,
                    env,
                    Some(collect_log3),
                    None,
                    None,
                    None,
                )
            } else {
                (api.InstantiateCoSimulation)(
                    n.as_ptr(),
                    token.as_ptr(),
                    ptr::null(),
                    0,
                    1,
                    1,
                    0,
                    ptr::null(),
                    0,
                    env,
                    Some(collect_log3),
                    None,
                )
            }
        };
        if c.is_null() {
            return Err(log.text());
        }
        Ok(Inst3 { c, log, meta })
    }

    /// [`Inst3::try_clocked`], which must succeed.
    pub fn clocked(meta: &'static ModelMeta, name: &str, scheduled: bool) -> Inst3 {
        Self::try_clocked(meta, name, scheduled).unwrap_or_else(|e| panic!("instantiation refused: {e}"))
    }

    pub fn enter_event_mode(&self) -> fmi3Status {
        unsafe { (api3().EnterEventMode)(self.c) }
    }

    pub fn enter_step_mode(&self) -> fmi3Status {
        unsafe { (api3().EnterStepMode)(self.c) }
    }

    pub fn set_clock(&self, vr: &[u32], on: &[u8]) -> fmi3Status {
        unsafe { (api3().SetClock)(self.c, vr.as_ptr(), vr.len(), on.as_ptr()) }
    }

    /// fmi3UpdateDiscreteStates; on fmi3OK the six output arguments must say that nothing
    /// more is needed (no further update, no time event of the FMU's own).
    pub fn update(&self) -> fmi3Status {
        let (mut a, mut b, mut c, mut d, mut e, mut t) = (7u8, 7u8, 7u8, 7u8, 7u8, f64::NAN);
        let s =
            unsafe { (api3().UpdateDiscreteStates)(self.c, &mut a, &mut b, &mut c, &mut d, &mut e, &mut t) };
        if s == fmi3OK {
            assert_eq!((a, b, c, d, e), (0, 0, 0, 0, 0), "fmi3UpdateDiscreteStates output flags");
        }
        s
    }

    pub fn activate(&self, clock: u32, t: f64) -> fmi3Status {
        unsafe { (api3().ActivateModelPartition)(self.c, clock, t) }
    }

    /// The FMI 3.0 value reference of a variable.
    pub fn vr(&self, name: &str) -> u32 {
        self.meta.by_name(name).unwrap_or_else(|| panic!("no variable {name}")).fmi3_vr()
    }

    pub fn init(&self, stop: Option<f64>) {
        let api = api3();
        unsafe {
            assert_eq!(
                (api.EnterInitializationMode)(self.c, 0, 0.0, 0.0, stop.is_some() as u8, stop.unwrap_or(0.0)),
                fmi3OK,
                "{}",
                self.log.text()
            );
            // fmi3Warning: parameters outside a theorem's conditions (the paper's h2).
            let s = (api.ExitInitializationMode)(self.c);
            assert!(matches!(s, fmi3OK | fmi3Warning), "{s:?}: {}", self.log.text());
        }
    }

    pub fn get_f64(&self, vr: &[u32]) -> Vec<f64> {
        let mut out = vec![0.0; vr.len()];
        let s = unsafe { (api3().GetFloat64)(self.c, vr.as_ptr(), vr.len(), out.as_mut_ptr(), vr.len()) };
        assert_eq!(s, fmi3OK, "{}", self.log.text());
        out
    }

    pub fn set_f64(&self, vr: &[u32], v: &[f64]) -> fmi3Status {
        unsafe { (api3().SetFloat64)(self.c, vr.as_ptr(), vr.len(), v.as_ptr(), v.len()) }
    }

    pub fn set_i64(&self, vr: &[u32], v: &[i64]) -> fmi3Status {
        unsafe { (api3().SetInt64)(self.c, vr.as_ptr(), vr.len(), v.as_ptr(), v.len()) }
    }

    pub fn set_i32(&self, vr: &[u32], v: &[i32]) -> fmi3Status {
        unsafe { (api3().SetInt32)(self.c, vr.as_ptr(), vr.len(), v.as_ptr(), v.len()) }
    }

    /// doStep with the four output arguments; returns (status, lastSuccessfulTime).
    pub fn step(&self, t: f64, h: f64) -> (fmi3Status, f64) {
        let (mut e, mut term, mut early, mut last) = (7u8, 7u8, 7u8, f64::NAN);
        let s = unsafe { (api3().DoStep)(self.c, t, h, 1, &mut e, &mut term, &mut early, &mut last) };
        if s == fmi3OK {
            assert_eq!((e, term, early), (0, 0, 0), "doStep output flags");
        }
        (s, last)
    }
}

impl Drop for Inst3 {
    fn drop(&mut self) {
        unsafe { (api3().FreeInstance)(self.c) };
    }
}

/// How the loop drives the controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    /// Co-Simulation without Event Mode: the controller samples inside fmi3DoStep.
    Steps,
    /// Co-Simulation with Event Mode: a tick per communication point.
    Events,
    /// Co-Simulation with Event Mode, the clock never activated (an importer that knows no
    /// clocks): the inputs are set in Step Mode and every tick runs inside fmi3DoStep.
    EventsUnticked,
    /// Scheduled Execution: a partition per communication point.
    Scheduled,
}

/// The closed loop trajectory -> controller <- plant as the native master runs it (Jacobi,
/// h = 1 ms), through the FMI 3.0 functions, with the controller driven in `mode`; the
/// algorithm is the Enumeration set with fmi3SetInt64. (error, current) at every
/// communication point.
pub fn clocked_loop(mode: Mode, algorithm: i64, stop: f64) -> (Vec<f64>, Vec<f64>) {
    let meta = |id: &str| ModelMeta::by_identifier(id).unwrap();
    let traj = Inst3::new(meta("ScanTrajectory"), "trajectory");
    let ctrl = match mode {
        Mode::Steps => Inst3::new(meta("WaferStageController"), "controller"),
        Mode::Events | Mode::EventsUnticked => {
            Inst3::clocked(meta("WaferStageController"), "controller", false)
        }
        Mode::Scheduled => Inst3::clocked(meta("WaferStageController"), "controller", true),
    };
    let plant = Inst3::new(meta("WaferStagePlant"), "plant");
    assert_eq!(ctrl.set_i64(&[ctrl.vr("algorithm")], &[algorithm]), fmi3OK);
    assert_eq!(plant.set_i32(&[plant.vr("noise_seed")], &[4]), fmi3OK);
    assert_eq!(plant.set_f64(&[plant.vr("disturbance_amplitude")], &[0.03]), fmi3OK);
    let h = 1e-3;
    let n = (stop / h).round() as usize;
    for i in [&traj, &ctrl, &plant] {
        i.init(Some(n as f64 * h));
    }
    let sample = fmi3_vr::clock(0);
    let r_vr = ["position", "velocity", "acceleration"].map(|v| traj.vr(v));
    let y_vr = [plant.vr("position_measured")];
    let u_vr = [ctrl.vr("current")];
    let c_in = ["position_measured", "reference_position", "reference_velocity", "reference_acceleration"]
        .map(|v| ctrl.vr(v));
    let p_in = [plant.vr("current")];
    let (mut error, mut current) = (vec![], vec![]);
    for k in 0..=n {
        let t = k as f64 * h;
        let r = traj.get_f64(&r_vr);
        let y = plant.get_f64(&y_vr);
        let inputs = [y[0], r[0], r[1], r[2]];
        let u = match mode {
            Mode::EventsUnticked if k == 0 => {
                // fmi3ExitInitializationMode entered Event Mode.
                assert_eq!(ctrl.enter_step_mode(), fmi3OK, "{}", ctrl.log.text());
                let u = ctrl.get_f64(&u_vr);
                assert_eq!(ctrl.set_f64(&c_in, &inputs), fmi3OK);
                u
            }
            Mode::Steps | Mode::EventsUnticked => {
                let u = ctrl.get_f64(&u_vr);
                assert_eq!(ctrl.set_f64(&c_in, &inputs), fmi3OK);
                u
            }
            Mode::Events => {
                // Event Mode at the tick (after fmi3ExitInitializationMode the instance is
                // in Event Mode already).
                if k > 0 {
                    assert_eq!(ctrl.enter_event_mode(), fmi3OK, "{}", ctrl.log.text());
                }
                assert_eq!(ctrl.set_clock(&[sample], &[1]), fmi3OK, "{}", ctrl.log.text());
                assert_eq!(ctrl.set_f64(&c_in, &inputs), fmi3OK, "{}", ctrl.log.text());
                assert_eq!(ctrl.update(), fmi3OK, "{}", ctrl.log.text());
                let u = ctrl.get_f64(&u_vr);
                assert_eq!(ctrl.enter_step_mode(), fmi3OK, "{}", ctrl.log.text());
                u
            }
            Mode::Scheduled => {
                assert_eq!(ctrl.set_f64(&c_in, &inputs), fmi3OK, "{}", ctrl.log.text());
                assert_eq!(ctrl.activate(sample, t), fmi3OK, "{}", ctrl.log.text());
                ctrl.get_f64(&u_vr)
            }
        };
        error.push(y[0] - r[0]);
        current.push(u[0]);
        if k == n {
            break;
        }
        assert_eq!(plant.set_f64(&p_in, &u), fmi3OK);
        let stepping: &[&Inst3] =
            if mode == Mode::Scheduled { &[&traj, &plant] } else { &[&traj, &ctrl, &plant] };
        for i in stepping {
            let (s, last) = i.step(t, h);
            assert_eq!(s, fmi3OK, "{}", i.log.text());
            assert_eq!(last, t + h);
        }
    }
    // The independent variable reads the time reached.
    assert_eq!(traj.get_f64(&[fmi3_vr::TIME]), [n as f64 * h]);
    (error, current)
}
