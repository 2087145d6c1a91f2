//! A watchdog for the fuzz tests: a call that never returns is as bad for a host as a
//! crash, so a call that runs longer than [`LIMIT`] aborts the process with a message naming
//! it (the test fails instead of stalling).

#![allow(dead_code)]

use std::io::Write;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, Once, OnceLock};
use std::time::{Duration, Instant};

/// The longest a single watched call may take.
pub const LIMIT: Duration = Duration::from_secs(60);

static BUSY_SINCE_MS: AtomicU64 = AtomicU64::new(0);
static CURRENT: Mutex<String> = Mutex::new(String::new());

fn now_ms() -> u64 {
    static EPOCH: OnceLock<Instant> = OnceLock::new();
    EPOCH.get_or_init(Instant::now).elapsed().as_millis() as u64 + 1
}

fn start() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        now_ms();
        std::thread::spawn(|| loop {
            std::thread::sleep(Duration::from_millis(250));
            let since = BUSY_SINCE_MS.load(Ordering::SeqCst);
            if since != 0 && now_ms().saturating_sub(since) > LIMIT.as_millis() as u64 {
                let what = CURRENT.lock().map(|s| s.clone()).unwrap_or_default();
                // Straight to the file descriptor: the test harness captures eprintln! of
                // threads spawned by a test, and that buffer is lost at the abort.
                let _ = writeln!(
                    std::io::stderr(),
                    "watchdog: a call did not return within {} s: {what}",
                    LIMIT.as_secs()
                );
                std::process::abort();
            }
        });
    });
}

/// Runs `f` (one FMI call, or a few) under the watchdog; `what` names it in the message.
/// Calls are watched one at a time: use it from one thread.
pub fn watched<T>(what: impl FnOnce() -> String, f: impl FnOnce() -> T) -> T {
    start();
    if let Ok(mut c) = CURRENT.lock() {
        *c = what();
    }
    BUSY_SINCE_MS.store(now_ms(), Ordering::SeqCst);
    let r = f();
    BUSY_SINCE_MS.store(0, Ordering::SeqCst);
    r
}
