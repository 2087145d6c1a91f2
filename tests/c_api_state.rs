//! FMU states through the C API: fmi2Get/Set/FreeFMUstate and the serialized form, for
//! each model. A restored run must continue bit for bit like the uninterrupted one.

mod common;

use common::*;
use std::ptr;

const SPLIT: usize = 500;
const TAIL: usize = 1000;

/// An instance of `model` set up for the state tests: the plant with sensor noise and a
/// disturbance on; the controller with `algorithm`. Returns the instance in StepComplete,
/// or the log when the initialization fails.
fn prepared(model: Model, algorithm: i32) -> Result<Inst, String> {
    let i = Inst::new(model);
    match model {
        Model::Plant => {
            i.ok(
                i.set_real(&[plant::vr::SENSOR_NOISE, plant::vr::DISTURBANCE_AMPLITUDE], &[2e-7, 0.03]),
                "noise",
            );
            i.ok(i.set_integer(&[plant::vr::NOISE_SEED], &[42]), "seed");
        }
        Model::Controller => {
            let s = i.set_integer(&[ctrl::vr::ALGORITHM], &[algorithm]);
            if s != fmi2OK {
                return Err(format!(
                    "fmi2SetInteger(algorithm = {algorithm}) = {s:?}: {}",
                    describe(&i.log.all())
                ));
            }
        }
        Model::Trajectory | Model::Testbed => {}
    }
    i.ok(i.setup(0.0, None), "setup");
    i.ok(i.enter(), "enter");
    let s = i.exit();
    if s != fmi2OK && s != fmi2Warning {
        return Err(format!("fmi2ExitInitializationMode = {s:?}: {}", describe(&i.log.all())));
    }
    Ok(i)
}

/// Checks get/set and serialize/deserialize of a state taken after SPLIT steps: the next
/// TAIL steps equal those of an uninterrupted run, bit for bit.
fn round_trip(model: Model, algorithm: i32) -> Result<(), String> {
    let reference = prepared(model, algorithm)?;
    let full = run_steps(&reference, 0, SPLIT + TAIL);
    let tail = &full[SPLIT..];
    assert!(tail.windows(2).any(|w| w[0] != w[1]), "{}: the outputs change over the tail", model.id());

    let i = prepared(model, algorithm)?;
    run_steps(&i, 0, SPLIT);
    let at_split = i.outputs_bits();
    let mut s = ptr::null_mut();
    i.ok(i.get_state(&mut s), "fmi2GetFMUstate");
    assert!(!s.is_null());
    let bytes = i.serialize(s);
    let a = run_steps(&i, SPLIT, SPLIT + TAIL);
    check(model, "the run that took the state", tail, &a)?;

    // fmi2SetFMUstate in the same instance, after it went on.
    i.ok(i.set_state(s), "fmi2SetFMUstate");
    assert_eq!(i.outputs_bits(), at_split, "{}: outputs restored", model.id());
    assert_eq!(i.time(), (SPLIT - 1) as f64 * H + H, "time restored");
    let b = run_steps(&i, SPLIT, SPLIT + TAIL);
    check(model, "fmi2SetFMUstate", tail, &b)?;

    // Deserialized into a fresh instance with the compiled start values.
    let j = Inst::new(model);
    let mut d = ptr::null_mut();
    j.ok(j.deserialize(&bytes, &mut d), "fmi2DeSerializeFMUstate");
    assert!(!d.is_null());
    j.ok(j.set_state(d), "fmi2SetFMUstate(deserialized)");
    assert_eq!(j.outputs_bits(), at_split);
    let c = run_steps(&j, SPLIT, SPLIT + TAIL);
    check(model, "deserialized into a new instance", tail, &c)?;
    // Its serialization is the same bytes.
    assert_eq!(j.serialize(d), bytes, "{}: serialize(deserialize(b)) == b", model.id());

    j.ok(j.free_state(&mut d), "free");
    i.ok(i.free_state(&mut s), "free");
    assert!(s.is_null() && d.is_null());
    Ok(())
}

fn check(model: Model, what: &str, want: &[Vec<u64>], got: &[Vec<u64>]) -> Result<(), String> {
    match first_difference(want, got) {
        None => Ok(()),
        Some(k) => Err(format!(
            "{}: {what}: step {} after the split differs from the uninterrupted run: {:?} vs {:?}",
            model.id(),
            k,
            want.get(k).map(|v| v.iter().map(|b| f64::from_bits(*b)).collect::<Vec<_>>()),
            got.get(k).map(|v| v.iter().map(|b| f64::from_bits(*b)).collect::<Vec<_>>())
        )),
    }
}

#[test]
fn plant_state_with_noise_continues_bit_identically() {
    round_trip(Model::Plant, 0).unwrap();
}

#[test]
fn trajectory_state_continues_bit_identically() {
    round_trip(Model::Trajectory, 0).unwrap();
}

#[test]
fn pid_controller_state_continues_bit_identically() {
    round_trip(Model::Controller, PID).unwrap();
}

/// Serialized size after `a` and after `b` steps.
fn sizes(model: Model, algorithm: i32, a: usize, b: usize) -> Result<(usize, usize), String> {
    let i = prepared(model, algorithm)?;
    let size = |i: &Inst| {
        let mut s = ptr::null_mut();
        i.ok(i.get_state(&mut s), "get");
        let (st, n) = i.state_size(s);
        i.ok(st, "size");
        assert_eq!(i.serialize(s).len(), n);
        i.ok(i.free_state(&mut s), "free");
        n
    };
    run_steps(&i, 0, a);
    let na = size(&i);
    run_steps(&i, a, b);
    Ok((na, size(&i)))
}

#[test]
fn controller_state_for_every_algorithm() {
    let names = ["PID", "SMC", "FOSTA", "ANN_FSA"];
    let mut passed = Vec::new();
    let mut failed = Vec::new();
    for (alg, name) in (1..=4).zip(names) {
        match round_trip(Model::Controller, alg) {
            Ok(()) => passed.push(format!("{name}: state round trip")),
            Err(e) => failed.push(format!("{name} ({alg}): state round trip: {e}")),
        }
        match sizes(Model::Controller, alg, 10, 10_000) {
            Ok((a, b)) if a == b => passed.push(format!("{name}: constant serialized size")),
            Ok((a, b)) => failed
                .push(format!("{name} ({alg}): serialized size {a} bytes after 10 steps, {b} after 10000")),
            Err(e) => failed.push(format!("{name} ({alg}): serialized size: {e}")),
        }
    }
    println!("controller, passed: {passed:?}");
    assert!(failed.is_empty(), "passed: {passed:?}; failed:\n  {}", failed.join("\n  "));
}

#[test]
fn serialized_size_does_not_grow_with_the_run() {
    let mut differ = Vec::new();
    for (model, alg) in variants(&Model::ALL) {
        let (a, b) = sizes(model, alg, 10, 10_000).unwrap();
        if a != b {
            differ.push(format!("{}: {a} bytes after 10 steps, {b} after 10000", variant_id(model, alg)));
        }
    }
    assert!(differ.is_empty(), "serialized state size changes with the run: {differ:?}");
}

#[test]
fn serialization_is_deterministic() {
    for (model, alg) in variants(&Model::ALL) {
        let id = variant_id(model, alg);
        let x = prepared(model, alg).unwrap();
        let y = prepared(model, alg).unwrap();
        run_steps(&x, 0, 77);
        run_steps(&y, 0, 77);
        let (mut sx, mut sy) = (ptr::null_mut(), ptr::null_mut());
        x.ok(x.get_state(&mut sx), "get");
        y.ok(y.get_state(&mut sy), "get");
        let bx = x.serialize(sx);
        assert_eq!(bx, x.serialize(sx), "{id}: the same state serializes twice alike");
        assert_eq!(bx, y.serialize(sy), "{id}: equal instances serialize alike");
        x.ok(x.free_state(&mut sx), "free");
        y.ok(y.free_state(&mut sy), "free");
    }
}

fn state_bytes(model: Model, algorithm: i32) -> Vec<u8> {
    let i = prepared(model, algorithm).unwrap();
    run_steps(&i, 0, 20);
    let mut s = ptr::null_mut();
    i.ok(i.get_state(&mut s), "get");
    let b = i.serialize(s);
    i.ok(i.free_state(&mut s), "free");
    b
}

#[test]
fn truncated_corrupted_and_foreign_bytes_are_refused() {
    for (model, alg) in variants(&Model::ALL) {
        let id = variant_id(model, alg);
        let good = state_bytes(model, alg);
        let n = good.len();
        let mut cases: Vec<(String, Vec<u8>, &str)> = vec![
            ("empty".into(), vec![], "truncated"),
            ("first 8 bytes".into(), good[..8].to_vec(), "truncated"),
            ("half".into(), good[..n / 2].to_vec(), "truncated"),
            ("last byte missing".into(), good[..n - 1].to_vec(), "truncated"),
            ("a trailing byte".into(), [&good[..], &[0u8]].concat(), "trailing|checksum"),
        ];
        for (at, what) in
            [(0, "magic"), (9, "version"), (n / 2, "checksum"), (n - 10, "checksum"), (n - 1, "checksum")]
        {
            let mut b = good.clone();
            b[at] ^= 0x01;
            cases.push((format!("byte {at} of {n} flipped"), b, what));
        }
        for other in Model::ALL.into_iter().filter(|&o| o != model) {
            cases.push((
                format!("a state of {}", other.id()),
                state_bytes(other, PID),
                "belongs to the model",
            ));
        }
        let i = prepared(model, alg).unwrap();
        run_steps(&i, 0, 3);
        let before = i.outputs_bits();
        for (what, bytes, needle) in &cases {
            let mut s: fmi2FMUstate = ptr::null_mut();
            i.log.clear();
            // An empty buffer is still a valid (non-NULL) pointer with size 0.
            let p = if bytes.is_empty() { [0u8; 1].as_ptr() } else { bytes.as_ptr() };
            // SAFETY: `p` is valid for bytes.len() bytes.
            let st = unsafe { (i.api.DeSerializeFMUstate)(i.c, p as *const _, bytes.len(), &mut s) };
            i.refused(st, fmi2Error, needle, &format!("fmi2DeSerializeFMUstate({what})"));
            assert!(s.is_null(), "{id}: {what}: a refused deserialization created a state");
        }
        // Nothing changed and the instance goes on; the good bytes still work.
        assert_eq!(i.outputs_bits(), before);
        i.step(H);
        let mut s = ptr::null_mut();
        i.ok(i.deserialize(&good, &mut s), "the good bytes");
        i.ok(i.free_state(&mut s), "free");
    }
}

#[test]
fn states_of_another_model_are_refused() {
    let p = prepared(Model::Plant, PID).unwrap();
    let t = prepared(Model::Trajectory, PID).unwrap();
    let mut ps = ptr::null_mut();
    p.ok(p.get_state(&mut ps), "get plant state");
    let mut ts = ptr::null_mut();
    t.ok(t.get_state(&mut ts), "get trajectory state");

    t.expect(fmi2Error, "taken from the model", "SetFMUstate(plant state) into the trajectory", |t| {
        t.set_state(ps)
    });
    t.expect(fmi2Error, "taken from the model", "SerializedFMUstateSize(plant state)", |t| {
        t.state_size(ps).0
    });
    t.expect(fmi2Error, "taken from the model", "SerializeFMUstate(plant state)", |t| {
        let mut buf = vec![0u8; 65536];
        unsafe { (t.api.SerializeFMUstate)(t.c, ps, buf.as_mut_ptr() as *mut _, buf.len()) }
    });
    t.expect(fmi2Error, "taken from the model", "GetFMUstate into an existing plant state", |t| {
        let mut s = ps;
        let r = t.get_state(&mut s);
        assert_eq!(s, ps);
        r
    });
    t.expect(fmi2Error, "taken from the model", "FreeFMUstate(plant state) with the trajectory", |t| {
        let mut s = ps;
        let r = t.free_state(&mut s);
        assert_eq!(s, ps, "a refused free must not clear the pointer");
        r
    });
    // Both instances and both states are intact.
    t.step(H);
    p.step(H);
    p.ok(p.set_state(ps), "the plant's own state");
    t.ok(t.set_state(ts), "the trajectory's own state");
    p.ok(p.free_state(&mut ps), "free");
    t.ok(t.free_state(&mut ts), "free");
}

#[test]
fn free_state_clears_the_pointer() {
    for (model, alg) in variants(&Model::ALL) {
        let i = prepared(model, alg).unwrap();
        let mut s = ptr::null_mut();
        i.ok(i.get_state(&mut s), "get");
        assert!(!s.is_null());
        i.expect(fmi2OK, "", "free", |i| i.free_state(&mut s));
        assert!(s.is_null(), "{}: fmi2FreeFMUstate sets *FMUstate = NULL", variant_id(model, alg));
        i.expect(fmi2OK, "", "free(&NULL) is ignored", |i| i.free_state(&mut s));
    }
}

#[test]
fn get_state_into_an_existing_state_overwrites_it() {
    for (model, alg) in variants(&Model::ALL) {
        let id = variant_id(model, alg);
        let i = prepared(model, alg).unwrap();
        run_steps(&i, 0, 10);
        let mut s = ptr::null_mut();
        i.ok(i.get_state(&mut s), "get at step 10");
        let at10 = i.serialize(s);
        run_steps(&i, 10, 20);
        let t20 = i.time();
        let out20 = i.outputs_bits();
        i.expect(fmi2OK, "", "GetFMUstate into the existing state", |i| i.get_state(&mut s));
        assert!(!s.is_null());
        assert_ne!(i.serialize(s), at10, "{id}: the state was overwritten");
        run_steps(&i, 20, 30);
        i.ok(i.set_state(s), "set");
        assert_eq!(i.time(), t20, "{id}: the overwritten state is the one of step 20");
        assert_eq!(i.outputs_bits(), out20);
        // DeSerializeFMUstate into an existing state overwrites it too.
        i.expect(fmi2OK, "", "DeSerializeFMUstate into the existing state", |i| i.deserialize(&at10, &mut s));
        i.ok(i.set_state(s), "set");
        assert_eq!(i.time(), 9.0 * H + H, "the time of step 10");
        i.ok(i.free_state(&mut s), "free");
    }
}

#[test]
fn a_state_is_a_deep_copy_and_restores_the_fsm_state() {
    for (model, alg) in variants(&Model::ALL) {
        let i = prepared(model, alg).unwrap();
        run_steps(&i, 0, 5);
        let mut s = ptr::null_mut();
        i.ok(i.get_state(&mut s), "get");
        let bytes = i.serialize(s);
        run_steps(&i, 5, 50);
        assert_eq!(
            i.serialize(s),
            bytes,
            "{}: stepping on does not change a taken state",
            variant_id(model, alg)
        );
        i.ok(i.terminate(), "terminate");
        i.expect(fmi2OK, "", "SetFMUstate from Terminated", |i| i.set_state(s));
        i.expect(fmi2OK, "", "doStep after restoring a StepComplete state", |i| i.do_step(5.0 * H, H));
        // A state taken in Instantiated brings the instance back there.
        let j = Inst::new(model).with_algorithm(alg);
        let mut s0 = ptr::null_mut();
        j.ok(j.get_state(&mut s0), "get in Instantiated");
        j.init(0.0, None);
        j.step(H);
        j.ok(j.set_state(s0), "set the Instantiated state");
        j.expect(fmi2OK, "", "setupExperiment after restoring Instantiated", |j| j.setup(0.0, None));
        j.ok(j.free_state(&mut s0), "free");
        i.ok(i.free_state(&mut s), "free");
    }
}

/// FMI 2.0, 2.1.3: after fmi2Error "it can be tried to restart the simulation from a
/// formerly stored FMU state by calling fmi2SetFMUstate".
#[test]
fn set_state_recovers_from_the_error_state() {
    let make = || {
        let i = Inst::new(Model::Plant);
        i.ok(i.set_real(&[plant::vr::MASS], &[1e-3]), "mass");
        i.init(0.0, None);
        i
    };
    let reference = make();
    let want = run_steps(&reference, 0, 100);
    let i = make();
    run_steps(&i, 0, 30);
    let mut s = ptr::null_mut();
    i.ok(i.get_state(&mut s), "get");
    i.ok(i.set_real(&[plant::vr::EXTERNAL_FORCE], &[1e308]), "huge force");
    i.expect(fmi2Error, "Error state", "the failing step", |i| i.do_step(30.0 * H, H));
    i.expect(fmi2Error, "must not be called in state Error", "doStep in Error", |i| i.do_step(30.0 * H, H));
    i.expect(fmi2OK, "", "SetFMUstate in Error", |i| i.set_state(s));
    let got = run_steps(&i, 30, 100);
    assert_eq!(first_difference(&want[30..], &got), None, "the run after recovering equals the reference");
    i.ok(i.free_state(&mut s), "free");
}

/// `bytes` with every 8-byte little-endian occurrence of `from` replaced by `to`, and the
/// checksum recomputed: a forged state that passes every format check.
fn forged(bytes: &[u8], from: f64, to: f64) -> (Vec<u8>, usize) {
    let (from, to) = (from.to_le_bytes(), to.to_le_bytes());
    let mut b = bytes[..bytes.len() - 4].to_vec();
    let mut hits = 0;
    let mut at = 0;
    while at + 8 <= b.len() {
        if b[at..at + 8] == from {
            b[at..at + 8].copy_from_slice(&to);
            hits += 1;
            at += 8;
        } else {
            at += 1;
        }
    }
    let crc = crc32fast::hash(&b);
    b.extend_from_slice(&crc.to_le_bytes());
    (b, hits)
}

/// A state whose checksum is right but whose fields are not (a parameter out of its range,
/// a NaN state, parameters that disagree with the restored variables) is refused at
/// fmi2DeSerializeFMUstate with a message, for every model and algorithm; the instance goes on.
#[test]
fn forged_states_with_a_recomputed_checksum_are_refused_field_by_field() {
    // (model, algorithm, the distinctive start value to forge, what it becomes, where it is).
    let cases: Vec<(Model, i32, u32, f64, f64, &str)> = vec![
        (Model::Plant, PID, plant::vr::MASS, 10.25, -10.25, "mass"),
        (Model::Plant, PID, plant::vr::MASS, 10.25, f64::NAN, "mass"),
        (Model::Trajectory, PID, traj::vr::SCAN_LENGTH, 0.0375, -0.0375, "scan_length"),
        (Model::Controller, 1, ctrl::vr::CURRENT_LIMIT, 2.75, -2.75, "current_limit"),
        (Model::Controller, 2, ctrl::vr::CURRENT_LIMIT, 2.75, -2.75, "current_limit"),
        (Model::Controller, 3, ctrl::vr::CURRENT_LIMIT, 2.75, -2.75, "current_limit"),
        (Model::Controller, 4, ctrl::vr::CURRENT_LIMIT, 2.75, -2.75, "current_limit"),
        (Model::Controller, 4, ctrl::vr::CURRENT_LIMIT, 2.75, f64::INFINITY, "current_limit"),
    ];
    for (model, algorithm, vr, value, forged_value, needle) in cases {
        let i = Inst::new(model);
        if model == Model::Controller {
            i.ok(i.set_integer(&[ctrl::vr::ALGORITHM], &[algorithm]), "algorithm");
        }
        i.ok(i.set_real(&[vr], &[value]), "the distinctive value");
        i.ok(i.setup(0.0, None), "setup");
        i.ok(i.enter(), "enter");
        let s = i.exit();
        assert!(s == fmi2OK || s == fmi2Warning, "{}: exit {s:?}", model.id());
        run_steps(&i, 0, 20);
        let mut st = ptr::null_mut();
        i.ok(i.get_state(&mut st), "get");
        let good = i.serialize(st);
        i.ok(i.free_state(&mut st), "free");
        let (bad, hits) = forged(&good, value, forged_value);
        assert!(hits >= 1, "{}: {value} not found in the state", model.id());
        let before = i.outputs_bits();
        let mut s: fmi2FMUstate = ptr::null_mut();
        i.log.clear();
        let what = format!("{} (algorithm {algorithm}) with {needle} = {forged_value}", model.id());
        // The message names the field (and says the state is not valid).
        i.refused(i.deserialize(&bad, &mut s), fmi2Error, needle, &what);
        assert!(s.is_null(), "{what}: a refused deserialization created a state");
        // Only the variable store forged, not the model: the two disagree, also refused.
        if hits >= 2 {
            let mut only_first = good.clone();
            let from = value.to_le_bytes();
            let at = only_first.windows(8).position(|w| w == from).unwrap();
            only_first[at..at + 8].copy_from_slice(&forged_value.to_le_bytes());
            let n = only_first.len();
            let crc = crc32fast::hash(&only_first[..n - 4]);
            only_first[n - 4..].copy_from_slice(&crc.to_le_bytes());
            i.log.clear();
            i.refused(i.deserialize(&only_first, &mut s), fmi2Error, "the state is not valid", &what);
        }
        assert_eq!(i.outputs_bits(), before);
        i.step(H);
    }
}
