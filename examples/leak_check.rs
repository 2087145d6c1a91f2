//! The C-API test host of `tests/leak_host` as a program, for valgrind's memcheck by hand
//! (`tests/memory.rs` runs the same host under valgrind from its own test binary).
//!
//! It loads the built cdylib with `dlopen` (the path given as the second argument, else
//! `target/<profile>/libwafer_fmu.so` or `target/<profile>/deps/libwafer_fmu.so` beside this
//! example's folder) and runs `cycles` cycles (the first argument, default 1,000) of the
//! three models' life cycle with FMU states, reset and the usual host mistakes (see
//! `tests/leak_host/mod.rs`).
//!
//! ```sh
//! cargo build --release --example leak_check
//! valgrind --tool=memcheck --leak-check=full --errors-for-leak-kinds=definite \
//!     --error-exitcode=1 target/release/examples/leak_check 1000 [path/to/libwafer_fmu.so]
//! ```
//!
//! Exit code 0 when every call returned what it must.

#[path = "../tests/common/mod.rs"]
mod common;
#[path = "../tests/leak_host/mod.rs"]
mod leak_host;

use common::*;
use std::path::PathBuf;
use std::sync::OnceLock;
use std::time::Instant;

/// The library: the given path, else the cdylib cargo built beside this example.
fn library(arg: Option<String>) -> PathBuf {
    if let Some(p) = arg {
        return PathBuf::from(p);
    }
    let exe = std::env::current_exe().expect("current_exe");
    let profile = exe.parent().and_then(|examples| examples.parent()).expect("target/<profile>/examples");
    let name = if cfg!(windows) { "wafer_fmu.dll" } else { "libwafer_fmu.so" };
    [profile.join(name), profile.join("deps").join(name)]
        .into_iter()
        .find(|p| p.is_file())
        .unwrap_or_else(|| panic!("no {name} in {} or its deps/: build the library first", profile.display()))
}

fn main() {
    let mut args = std::env::args().skip(1);
    let cycles: usize = match args.next() {
        None => 1000,
        Some(a) => a.parse().unwrap_or_else(|_| panic!("usage: leak_check [cycles [library]], got {a:?}")),
    };
    // In a static, so that the library stays loaded and reachable until the process ends.
    static API: OnceLock<Api> = OnceLock::new();
    let api = API.get_or_init(|| Api::load(&library(args.next())));
    let started = Instant::now();
    let steps = leak_host::run(api, cycles);
    println!(
        "leak_check: {cycles} cycles, {} instances, {steps} steps in {:.1} s; library {}",
        cycles * Model::ALL.len(),
        started.elapsed().as_secs_f64(),
        api.path.display()
    );
}
