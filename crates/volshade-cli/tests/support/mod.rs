//! What the command-line tests share: running the binary, and a scratch
//! folder per test binary and process.

use std::path::PathBuf;
use std::process::{Command, Output};

/// `volshade ARGS`, run to its end.
pub fn volshade(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_volshade"))
        .args(args)
        .output()
        .expect("the volshade binary runs")
}

/// A path `name` in this test binary's scratch folder.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "volshade-{}-{}",
        env!("CARGO_CRATE_NAME"),
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}
