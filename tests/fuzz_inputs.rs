//! Fuzzing the two parsers a hostile host or user feeds: the FMU-state deserializer (through
//! `fmi2DeSerializeFMUstate` of the cdylib) and the exporter's configuration parser
//! (`Config::parse`).
//!
//! Deserializer: every truncation and every single-bit flip of real states of each model (the three loop FMUs and the testbed) in
//! each state of the state machine, appended bytes, another model's GUID, another format
//! version and length fields pointing past the end (with the checksum left and with it
//! recomputed, so that each check behind the checksum is reached too), then random bytes
//! and random mutations (proptest). Each must return fmi2Error with a message naming the
//! failed check, leave `*FMUstate` untouched and the instance usable. Random mutations are
//! also run with the checksum recomputed ("forged", what no accident produces): such bytes
//! may decode into a state no FMU made; it must still be safe: restored or refused, and
//! steps from it return a status in time (fmi2Error with a message where the model cannot
//! go on; a panic of the model caught at the FMI boundary counts as such and is reported).
//!
//! Config parser: random TOML documents built from the real section and parameter names
//! with values of every TOML type (NaN, infinities and huge numbers included), and random
//! edits of valid configurations. `Config::parse` must never panic; an error names the
//! source and either says the text is not valid TOML or names a section or key of the text.
//!
//! `WAFER_FMU_LONG_FUZZ=1` multiplies the random cases by 100.

mod common;
mod watchdog;

use common::*;
use proptest::prelude::*;
use proptest::test_runner::{Config as PtConfig, RngAlgorithm, TestCaseError, TestRng, TestRunner};
use std::os::raw::c_int;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::ptr;
use std::sync::atomic::{AtomicU64, Ordering};
use wafer_fmu_tools::export::config::Config;
use watchdog::watched;

fn long_run() -> bool {
    std::env::var_os("WAFER_FMU_LONG_FUZZ").is_some_and(|v| v != "0" && !v.is_empty())
}

fn cases(normal: u32) -> u32 {
    if long_run() {
        normal * 100
    } else {
        normal
    }
}

fn runner(cases: u32, seed: u64) -> TestRunner {
    let mut bytes = [0u8; 32];
    bytes[..8].copy_from_slice(&seed.to_le_bytes());
    let config = PtConfig { cases, failure_persistence: None, ..PtConfig::default() };
    TestRunner::new_with_rng(config, TestRng::from_seed(RngAlgorithm::ChaCha, &bytes))
}

// ---------------------------------------------------------------- FMU states

/// Offsets of the serialized layout (src/fmi2/state.rs).
const VERSION_AT: usize = 8;
const GUID_LEN_AT: usize = 12;
const GUID_AT: usize = 14;

fn guid_len(b: &[u8]) -> usize {
    u16::from_le_bytes([b[GUID_LEN_AT], b[GUID_LEN_AT + 1]]) as usize
}

fn payload_len_at(b: &[u8]) -> usize {
    GUID_AT + guid_len(b)
}

/// Recomputes the trailing CRC-32 over everything before it.
fn fix_crc(b: &mut [u8]) {
    let n = b.len();
    let crc = crc32fast::hash(&b[..n - 4]);
    b[n - 4..].copy_from_slice(&crc.to_le_bytes());
}

/// An instance of `model` brought into a state of the state machine, and its state's bytes.
fn prepared(model: Model, which: usize) -> (Inst, Vec<u8>) {
    let i = Inst::logging(model).pid();
    match which {
        0 => {}
        1 => {
            i.ok(i.setup(0.0, None), "setup");
            i.ok(i.enter(), "enter");
        }
        _ => {
            i.init(0.0, None);
            run_steps(&i, 0, 20);
            if which == 3 {
                i.ok(i.terminate(), "terminate");
            }
        }
    }
    let mut s = ptr::null_mut();
    i.ok(i.get_state(&mut s), "get");
    let b = i.serialize(s);
    i.ok(i.free_state(&mut s), "free");
    i.log.clear();
    (i, b)
}

const STATES: [&str; 4] = ["Instantiated", "InitializationMode", "StepComplete", "Terminated"];

/// fmi2DeSerializeFMUstate of `bytes`, into a fresh (NULL) state pointer. Returns the status,
/// the log and the state (NULL unless OK).
fn deserialize(i: &Inst, bytes: &[u8]) -> (fmi2Status, Vec<Message>, fmi2FMUstate) {
    let mut s: fmi2FMUstate = ptr::null_mut();
    i.log.clear();
    let one = [0u8; 1];
    let p = if bytes.is_empty() { one.as_ptr() } else { bytes.as_ptr() };
    // SAFETY: `p` holds bytes.len() bytes.
    let st = unsafe { (i.api.DeSerializeFMUstate)(i.c, p as *const _, bytes.len(), &mut s) };
    (st, i.log.take(), s)
}

/// Refused with a message containing one of `needle`'s `|`-separated words, and no state.
fn refused(i: &Inst, bytes: &[u8], needle: &str, what: &str) -> Result<(), String> {
    let (st, msgs, s) = deserialize(i, bytes);
    if st != fmi2Error {
        if !s.is_null() {
            let mut s = s;
            i.free_state(&mut s);
        }
        return Err(format!("{what}: {st:?}, expected fmi2Error; log: {}", describe(&msgs)));
    }
    if !s.is_null() {
        return Err(format!("{what}: refused but *FMUstate was written"));
    }
    let ok = msgs.iter().any(|m| {
        m.status == fmi2Error as c_int
            && m.format == "%s"
            && m.text.contains("fmi2DeSerializeFMUstate")
            && needle.split('|').any(|n| m.text.contains(n))
    });
    if !ok {
        return Err(format!("{what}: no error message mentioning {needle:?}: {}", describe(&msgs)));
    }
    Ok(())
}

#[test]
fn every_truncation_and_bit_flip_of_real_states_is_refused() {
    let mut tried = 0usize;
    let mut failures = Vec::new();
    for model in Model::EVERY {
        for (which, st) in STATES.iter().enumerate() {
            let (i, good) = prepared(model, which);
            let n = good.len();
            let mut check = |bytes: &[u8], needle: &str, what: String| {
                tried += 1;
                if let Err(e) = refused(&i, bytes, needle, &format!("{} in {st}: {what}", model.id())) {
                    failures.push(e);
                }
            };
            for cut in 0..n {
                check(&good[..cut], "truncated|checksum|magic", format!("the first {cut} of {n} bytes"));
            }
            for at in 0..n {
                for bit in 0..8 {
                    let mut b = good.clone();
                    b[at] ^= 1 << bit;
                    // A flip is caught by the magic, the version or the checksum.
                    check(&b, "magic|version|checksum", format!("bit {bit} of byte {at} flipped"));
                }
            }
            for extra in [&[0u8][..], &[0xff; 3], &[0; 4], &good[..16]] {
                check(
                    &[&good[..], extra].concat(),
                    "checksum|after its payload",
                    format!("{} bytes appended", extra.len()),
                );
            }
            // Behind the checksum: bytes whose CRC is recomputed after the change.
            for other in Model::EVERY.into_iter().filter(|&o| o != model) {
                let g = other.guid().as_bytes();
                let mut b = good.clone();
                b[GUID_AT..GUID_AT + g.len()].copy_from_slice(g);
                check(&b, "checksum", format!("GUID of {} (checksum not fixed)", other.id()));
                fix_crc(&mut b);
                check(&b, "belongs to the model", format!("GUID of {} (checksum fixed)", other.id()));
            }
            // The format before this one, and versions never written.
            let current = wafer_fmu::fmi2::state::FORMAT_VERSION;
            for v in [0u32, current - 1, current + 7, u32::MAX] {
                let mut b = good.clone();
                b[VERSION_AT..VERSION_AT + 4].copy_from_slice(&v.to_le_bytes());
                check(&b, &format!("version {v}"), format!("version {v}"));
                fix_crc(&mut b);
                check(&b, &format!("version {v}"), format!("version {v} (checksum fixed)"));
            }
            let m_at = payload_len_at(&good);
            let m = u32::from_le_bytes(good[m_at..m_at + 4].try_into().unwrap());
            for len in [m + 1, m + 4, m + 1000, u32::MAX] {
                let mut b = good.clone();
                b[m_at..m_at + 4].copy_from_slice(&len.to_le_bytes());
                fix_crc(&mut b);
                check(&b, "truncated", format!("payload length {len} of {m} (past the end, checksum fixed)"));
            }
            for len in [m - 1, 0] {
                let mut b = good.clone();
                b[m_at..m_at + 4].copy_from_slice(&len.to_le_bytes());
                fix_crc(&mut b);
                check(
                    &b,
                    "after its payload|cannot be decoded",
                    format!("payload length {len} of {m} (checksum fixed)"),
                );
            }
            for len in [guid_len(&good) as u16 + 1, 1000, u16::MAX] {
                let mut b = good.clone();
                b[GUID_LEN_AT..GUID_LEN_AT + 2].copy_from_slice(&len.to_le_bytes());
                fix_crc(&mut b);
                check(
                    &b,
                    "truncated|belongs to|after its payload",
                    format!("GUID length {len} (checksum fixed)"),
                );
            }
            // Another model's bytes as they are.
            for other in Model::EVERY.into_iter().filter(|&o| o != model) {
                let (_, foreign) = prepared(other, which);
                check(&foreign, "belongs to the model", format!("a state of {}", other.id()));
            }
            // The good bytes still work and the instance is usable.
            let (s, msgs, mut state) = deserialize(&i, &good);
            assert_eq!(s, fmi2OK, "{}: the good bytes: {}", model.id(), describe(&msgs));
            i.ok(i.set_state(state), "set");
            i.ok(i.free_state(&mut state), "free");
            if which >= 2 && which != 3 {
                i.step(H);
            }
        }
    }
    println!("deserializer: {tried} corrupted states tried, {} not refused as expected", failures.len());
    assert!(
        failures.is_empty(),
        "{} of {tried} failed:\n  {}",
        failures.len(),
        failures[..failures.len().min(20)].join("\n  ")
    );
    assert!(tried > 40_000, "only {tried} cases");
}

#[test]
fn random_bytes_are_refused() {
    let insts: Vec<Inst> = Model::EVERY.into_iter().map(|m| prepared(m, 2).0).collect();
    let header = prepared(Model::Plant, 2).1[..GUID_AT].to_vec();
    let n = AtomicU64::new(0);
    let strategy = (0..insts.len(), any::<bool>(), prop::collection::vec(any::<u8>(), 0..2048));
    let r = runner(cases(2000), 11).run(&strategy, |(k, with_header, tail)| {
        n.fetch_add(1, Ordering::Relaxed);
        let bytes = if with_header { [&header[..], &tail[..]].concat() } else { tail };
        refused(
            &insts[k],
            &bytes,
            "truncated|checksum|magic|version",
            &format!("{} random bytes", bytes.len()),
        )
        .map_err(TestCaseError::fail)
    });
    if let Err(e) = r {
        panic!("{e}");
    }
    println!("deserializer: {} random byte strings refused", n.load(Ordering::Relaxed));
}

#[derive(Debug, Clone)]
enum Edit {
    Set(f64, u8),
    Flip(f64, u8),
    Insert(f64, u8),
    Remove(f64),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        4 => (0.0..1.0f64, any::<u8>()).prop_map(|(p, b)| Edit::Set(p, b)),
        4 => (0.0..1.0f64, 0u8..8).prop_map(|(p, b)| Edit::Flip(p, b)),
        1 => (0.0..1.0f64, any::<u8>()).prop_map(|(p, b)| Edit::Insert(p, b)),
        1 => (0.0..1.0f64).prop_map(Edit::Remove),
    ]
}

fn apply_edits(mut b: Vec<u8>, edits: &[Edit]) -> Vec<u8> {
    for e in edits {
        let n = b.len().max(1);
        let at = |p: f64| ((n as f64 * p) as usize).min(b.len().saturating_sub(1));
        match *e {
            Edit::Set(p, x) if !b.is_empty() => {
                let a = at(p);
                b[a] = x;
            }
            Edit::Flip(p, bit) if !b.is_empty() => {
                let a = at(p);
                b[a] ^= 1 << bit;
            }
            Edit::Insert(p, x) => {
                let a = at(p);
                b.insert(a, x);
            }
            Edit::Remove(p) if !b.is_empty() => {
                let a = at(p);
                b.remove(a);
            }
            _ => {}
        }
    }
    b
}

#[test]
fn random_mutations_are_refused_and_forged_ones_are_safe() {
    let prepared_all: Vec<(Model, usize, Inst, Vec<u8>)> = Model::EVERY
        .into_iter()
        .flat_map(|m| (0..4).map(move |w| (m, w)))
        .map(|(m, w)| {
            let (i, b) = prepared(m, w);
            (m, w, i, b)
        })
        .collect();
    let tried = AtomicU64::new(0);
    let forged_accepted = AtomicU64::new(0);
    let forged_stepped = AtomicU64::new(0);
    let forged_failed = AtomicU64::new(0);
    let forged_panics = AtomicU64::new(0);
    let strategy = (0..prepared_all.len(), prop::collection::vec(edit(), 1..6), any::<bool>());
    let r = runner(cases(3000), 12).run(&strategy, |(k, edits, forge)| {
        tried.fetch_add(1, Ordering::Relaxed);
        let (model, which, i, good) = &prepared_all[k];
        let mut b = apply_edits(good.clone(), &edits);
        if b == *good {
            return Ok(());
        }
        let what = format!(
            "{} in {}: {edits:?}{}",
            model.id(),
            STATES[*which],
            if forge { " (forged checksum)" } else { "" }
        );
        if !forge {
            return refused(i, &b, "truncated|checksum|magic|version", &what).map_err(TestCaseError::fail);
        }
        if b.len() >= 4 {
            fix_crc(&mut b);
        }
        let (st, msgs, mut s) = deserialize(i, &b);
        if msgs.iter().any(|m| m.text.contains("internal error")) {
            return Err(TestCaseError::fail(format!("{what}: a panic: {}", describe(&msgs))));
        }
        match st {
            fmi2Error => {
                if s.is_null() && msgs.iter().any(|m| m.status == fmi2Error as c_int) {
                    Ok(())
                } else {
                    Err(TestCaseError::fail(format!("{what}: refused without a message or with a state")))
                }
            }
            fmi2OK => {
                forged_accepted.fetch_add(1, Ordering::Relaxed);
                // Bytes whose checksum was forged can decode into a state no FMU produced
                // (a parameter of the wrong sign inside a controller, ...). Such a state
                // must still be safe: it restores or is refused, and steps from it return
                // a status (fmi2Error with a message when the model cannot go on), in time.
                let fresh = Inst::logging(*model).pid();
                let set = fresh.set_state(s);
                let mut all = fresh.log.take();
                let mut bad = !(set == fmi2OK || set == fmi2Error);
                if set == fmi2OK {
                    for _ in 0..3 {
                        let (ts, t) = fresh.real_status(FMI2_LAST_SUCCESSFUL_TIME);
                        if ts != fmi2OK {
                            break;
                        }
                        let st = watched(
                            || format!("{what}: fmi2DoStep({t:e}, {H}) from the forged state"),
                            || fresh.do_step(t, H),
                        );
                        let msgs = fresh.log.take();
                        bad |= !(st == fmi2OK || st == fmi2Warning || st == fmi2Error);
                        bad |= st == fmi2Error && !msgs.iter().any(|m| m.status == fmi2Error as c_int);
                        all.extend(msgs);
                        if st == fmi2Error {
                            forged_failed.fetch_add(1, Ordering::Relaxed);
                            break;
                        }
                        forged_stepped.fetch_add(1, Ordering::Relaxed);
                    }
                }
                if all.iter().any(|m| m.text.contains("internal error")) {
                    forged_panics.fetch_add(1, Ordering::Relaxed);
                }
                i.ok(i.free_state(&mut s), "free the accepted state");
                if bad {
                    return Err(TestCaseError::fail(format!("{what}: {set:?}: {}", describe(&all))));
                }
                Ok(())
            }
            other => Err(TestCaseError::fail(format!("{what}: status {other:?}"))),
        }
    });
    if let Err(e) = r {
        panic!("{e}");
    }
    println!(
        "deserializer: {} random mutations; forged checksums: {} decoded, {} steps from them OK, \
         {} refused with fmi2Error ({} of them a panic caught at the FMI boundary)",
        tried.load(Ordering::Relaxed),
        forged_accepted.load(Ordering::Relaxed),
        forged_stepped.load(Ordering::Relaxed),
        forged_failed.load(Ordering::Relaxed),
        forged_panics.load(Ordering::Relaxed),
    );
    // Every intact state of the preparation is still usable by its instance.
    for (model, which, i, good) in &prepared_all {
        let (st, msgs, mut s) = deserialize(i, good);
        assert_eq!(st, fmi2OK, "{} in {}: {}", model.id(), STATES[*which], describe(&msgs));
        i.ok(i.free_state(&mut s), "free");
    }
}

// ---------------------------------------------------------------- configuration

/// Names a configuration may use: the sections and each model's parameter names, plus
/// near misses.
fn names() -> (Vec<&'static str>, Vec<Vec<&'static str>>) {
    let sections = wafer_fmu_tools::export::config::SECTIONS;
    let keys = sections
        .iter()
        .map(|(s, id)| {
            let meta = ModelMeta::by_identifier(id).unwrap();
            let mut k: Vec<&str> = meta.variables.iter().map(|v| v.name).collect();
            if *s == "controller" {
                k.push("preset");
            }
            k
        })
        .collect();
    (sections.iter().map(|(s, _)| *s).collect(), keys)
}

#[derive(Debug, Clone)]
enum TomlVal {
    Float(f64),
    Special(u8),
    Int(i64),
    Str(String),
    Bool(bool),
    Array(Vec<i64>),
    Table,
    Date,
}

fn toml_val() -> impl Strategy<Value = TomlVal> {
    prop_oneof![
        4 => any::<f64>().prop_map(TomlVal::Float),
        4 => (-2.0..2.0f64).prop_map(|x| TomlVal::Float(x * 10f64.powi((x * 7.0) as i32))),
        2 => any::<u8>().prop_map(TomlVal::Special),
        3 => prop_oneof![any::<i64>(), -10i64..10].prop_map(TomlVal::Int),
        2 => "[A-Za-z_%\"\\\\ ]{0,12}".prop_map(TomlVal::Str),
        1 => prop::sample::select(vec!["PID", "SMC", "FOSTA", "ANN_FSA", "paper", "theorem", "best"])
            .prop_map(|s| TomlVal::Str(s.to_string())),
        1 => any::<bool>().prop_map(TomlVal::Bool),
        1 => prop::collection::vec(any::<i64>(), 0..3).prop_map(TomlVal::Array),
        1 => Just(TomlVal::Table),
        1 => Just(TomlVal::Date),
    ]
}

fn render(v: &TomlVal) -> String {
    match v {
        TomlVal::Float(x) if x.is_nan() => "nan".into(),
        TomlVal::Float(x) if x.is_infinite() => if *x > 0.0 { "inf" } else { "-inf" }.into(),
        TomlVal::Float(x) => format!("{x:?}"),
        TomlVal::Special(i) => {
            ["nan", "+inf", "-inf", "-nan", "1e309", "-0.0", "0x7fffffff", "1_000", "1e-400", "2147483648"]
                [*i as usize % 10]
                .into()
        }
        TomlVal::Int(i) => i.to_string(),
        TomlVal::Str(s) => format!("{s:?}"),
        TomlVal::Bool(b) => b.to_string(),
        TomlVal::Array(a) => format!("{a:?}"),
        TomlVal::Table => "{ a = 1 }".into(),
        TomlVal::Date => "1979-05-27T07:32:00Z".into(),
    }
}

/// A `key = value` line: which key of the section's pool, with a typo appended or not.
type Entry = (u16, bool, TomlVal);

#[derive(Debug, Clone)]
struct Doc {
    sections: Vec<(u8, Vec<Entry>)>,
    top: Vec<(u16, TomlVal)>,
}

fn doc() -> impl Strategy<Value = Doc> {
    let entry = (any::<u16>(), prop::bool::weighted(0.1), toml_val());
    let section = (any::<u8>(), prop::collection::vec(entry, 0..5));
    (prop::collection::vec(section, 0..4), prop::collection::vec((any::<u16>(), toml_val()), 0..2))
        .prop_map(|(sections, top)| Doc { sections, top })
}

/// The text of a document and the section and key names it uses.
fn doc_text(d: &Doc) -> (String, Vec<String>) {
    let (sections, keys) = names();
    let mut used = Vec::new();
    let mut s = String::new();
    for (k, v) in &d.top {
        let name = format!("top{}", k % 3);
        s.push_str(&format!("{name} = {}\n", render(v)));
        used.push(name);
    }
    let mut seen = std::collections::BTreeSet::new();
    for (sec, entries) in &d.sections {
        let j = *sec as usize % (sections.len() + 1);
        let name = if j < sections.len() { sections[j].to_string() } else { format!("sec{}", sec % 4) };
        if !seen.insert(name.clone()) {
            continue;
        }
        s.push_str(&format!("[{name}]\n"));
        used.push(name.clone());
        let mut keys_seen = std::collections::BTreeSet::new();
        for (k, typo, v) in entries {
            let pool = keys.get(j).map(|k| k.as_slice()).unwrap_or(&["x", "y"]);
            let mut key = pool[*k as usize % pool.len()].to_string();
            if *typo {
                key.push('s');
            }
            if !keys_seen.insert(key.clone()) {
                continue;
            }
            s.push_str(&format!("{key} = {}\n", render(v)));
            used.push(key);
        }
    }
    (s, used)
}

/// Config::parse never panics; an error names the source and the TOML problem or a name
/// used in the text.
fn check_config(text: &str, used: &[String]) -> Result<bool, String> {
    let r = catch_unwind(AssertUnwindSafe(|| Config::parse(text, "fuzz.toml")));
    match r {
        Err(p) => Err(format!(
            "Config::parse panicked on {text:?}: {}",
            p.downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default()
        )),
        Ok(Ok(_)) => Ok(true),
        Ok(Err(e)) => {
            if !e.starts_with("fuzz.toml: ") {
                return Err(format!("{text:?}: the message does not name the file: {e:?}"));
            }
            let names_it = e.contains("not valid TOML") || used.iter().any(|n| e.contains(n.as_str()));
            if !names_it {
                return Err(format!("{text:?}: the message names neither the TOML problem nor a key: {e:?}"));
            }
            Ok(false)
        }
    }
}

/// Keys and section names of a text that parses as TOML (for edited texts).
fn toml_names(text: &str) -> Vec<String> {
    fn walk(t: &toml::Table, out: &mut Vec<String>) {
        for (k, v) in t {
            out.push(k.clone());
            if let Some(t) = v.as_table() {
                walk(t, out);
            }
        }
    }
    let mut out = Vec::new();
    if let Ok(t) = text.parse::<toml::Table>() {
        walk(&t, &mut out);
    }
    out
}

#[test]
fn config_parser_never_panics_and_names_the_problem() {
    let counts = [AtomicU64::new(0), AtomicU64::new(0)];
    let r = runner(cases(3000), 13).run(&doc(), |d| {
        let (text, used) = doc_text(&d);
        let ok = check_config(&text, &used).map_err(TestCaseError::fail)?;
        counts[usize::from(ok)].fetch_add(1, Ordering::Relaxed);
        Ok(())
    });
    if let Err(e) = r {
        panic!("{e}");
    }
    let (err, ok) = (counts[0].load(Ordering::Relaxed), counts[1].load(Ordering::Relaxed));
    println!("config: {} random documents ({ok} accepted, {err} refused with a message)", ok + err);
    assert!(ok > 0 && err > 0, "the generator must produce both valid and invalid configurations");
}

#[test]
fn edited_configurations_never_panic() {
    let valid = [
        "[plant]\nmass = 12.5\ndisturbance_amplitude = 0.03\nnoise_seed = 7\n",
        "[controller]\nalgorithm = \"FOSTA\"\npreset = \"theorem\"\nh1 = 400.0\n",
        "[trajectory]\nscan_length = 0.04\ncycles = 2\n[testbed]\nstep = 1e-3\n",
        "# comment\n[controller]\nalgorithm = 4\nrho = 0.2\n\n[plant]\nsensor_noise = 1e-9\n",
    ];
    for v in valid {
        assert!(Config::parse(v, "x").is_ok(), "{v:?}: {:?}", Config::parse(v, "x"));
    }
    let n = AtomicU64::new(0);
    let strategy = (0..valid.len(), prop::collection::vec(edit(), 1..6));
    let r = runner(cases(3000), 14).run(&strategy, |(k, edits)| {
        n.fetch_add(1, Ordering::Relaxed);
        let b = apply_edits(valid[k].as_bytes().to_vec(), &edits);
        let Ok(text) = String::from_utf8(b) else { return Ok(()) };
        let used = toml_names(&text);
        check_config(&text, &used).map(|_| ()).map_err(TestCaseError::fail)
    });
    if let Err(e) = r {
        panic!("{e}");
    }
    println!("config: {} edited configurations", n.load(Ordering::Relaxed));
}
