//! Helpers shared by the integration tests: run `pkm` (and read its `--json`), check PNGs
//! and named errors; [`static_load`]: an independent static solve of the machine.

#![allow(dead_code)]

pub mod static_load;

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

/// Runs `pkm` with `args`, asserts success and returns stdout.
pub fn pkm_ok(args: &[&str]) -> String {
    let (code, out, err) = pkm(args);
    assert_eq!(code, 0, "{args:?}: {err}");
    out
}

/// A file committed under tests/readme/.
pub fn committed(name: &str) -> String {
    std::fs::read_to_string(format!(
        "{}/../../tests/readme/{name}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

/// Asserts that two texts agree token by token, numbers to a relative `tol` (plus an
/// absolute 1e-9 for values at round-off); units and punctuation around numbers are
/// ignored when parsing.
pub fn assert_same_text(fresh: &str, old: &str, tol: f64) {
    let fl: Vec<&str> = fresh.lines().collect();
    let ol: Vec<&str> = old.lines().collect();
    assert_eq!(fl.len(), ol.len(), "line count");
    for (a, b) in fl.iter().zip(&ol) {
        let ta: Vec<&str> = a.split_whitespace().collect();
        let tb: Vec<&str> = b.split_whitespace().collect();
        assert_eq!(ta.len(), tb.len(), "'{a}' vs '{b}'");
        for (x, y) in ta.iter().zip(&tb) {
            let num = |s: &str| {
                s.trim_matches(|c: char| !(c.is_ascii_digit() || c == '-' || c == '.' || c == 'e'))
                    .parse::<f64>()
                    .ok()
            };
            match (num(x), num(y)) {
                (Some(u), Some(v)) => assert!(
                    (u - v).abs() <= tol * u.abs().max(v.abs()) + 1e-9,
                    "'{x}' vs '{y}' in '{a}'"
                ),
                _ => assert_eq!(x, y, "in '{a}'"),
            }
        }
    }
}

/// Runs `pkm` with `args`, which must succeed, and parses its standard output as JSON.
pub fn json(args: &[&str]) -> serde_json::Value {
    let (code, out, err) = pkm(args);
    assert_eq!(code, 0, "{args:?}: {err}");
    serde_json::from_str(&out).unwrap()
}

/// The numbers of a JSON array.
pub fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}
