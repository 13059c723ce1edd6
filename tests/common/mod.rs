//! Helpers shared by the command-line tests: run `pkm`, check PNGs and named errors.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// Runs `pkm` with `args`: (exit code, stdout, stderr).
pub fn pkm(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_pkm"))
        .args(args)
        .output()
        .expect("run pkm");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A fresh directory name under the system temp dir for this test process.
pub fn temp_dir(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("pkm-{name}-{}", std::process::id()))
}

/// Asserts that `dir/name` is a PNG file.
pub fn assert_png(dir: &Path, name: &str) {
    let b = std::fs::read(dir.join(name)).unwrap();
    assert_eq!(&b[1..4], b"PNG", "{name}");
}

/// Asserts that every command fails with exit code 2 and an error naming the needle,
/// without a panic.
pub fn assert_named_errors(cases: &[(&[&str], &str)]) {
    for (args, needle) in cases {
        let (code, out, err) = pkm(args);
        assert_eq!(code, 2, "{args:?}: exit {code}, {out}{err}");
        assert!(err.contains(needle), "{args:?}: '{err}' lacks '{needle}'");
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    }
}
