//! Where the C-API tests find the cdylib they open.

use std::path::PathBuf;

/// The library `name` beside the test executable (`target/<profile>/deps/<test>-<hash>`):
/// the newer of `target/<profile>/deps/NAME`, which `cargo test` rebuilds, and
/// `target/<profile>/NAME`, which only `cargo build` refreshes.
pub fn beside_the_tests(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("current_exe");
    let deps = exe.parent().expect("deps folder");
    [Some(deps), deps.parent()]
        .into_iter()
        .flatten()
        .map(|d| d.join(name))
        .filter_map(|p| Some((std::fs::metadata(&p).ok()?.modified().ok()?, p)))
        .max_by_key(|(t, _)| *t)
        .map(|(_, p)| p)
        .unwrap_or_else(|| {
            panic!(
                "cannot find {name} beside {} (cargo builds the cdylib before integration tests)",
                exe.display()
            )
        })
}
