//! The README's figures (tests/readme/) are what the commands it names produce on
//! this code: regenerate them and compare.

use std::process::Command;

fn pkm(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_pkm"))
        .args(args)
        .output()
        .expect("run pkm");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn committed(name: &str) -> String {
    std::fs::read_to_string(format!(
        "{}/tests/readme/{name}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

#[test]
fn link_modes_table_is_current() {
    assert_eq!(pkm(&["link-modes"]), committed("link_modes.txt"));
}

#[test]
fn sweep_csv_is_current() {
    let dir = std::env::temp_dir().join(format!("pkm-readme-{}", std::process::id()));
    pkm(&["sweep", "--E", "200e9", "--out", dir.to_str().unwrap()]);
    let fresh = std::fs::read_to_string(dir.join("link_sweep.csv")).unwrap();
    let old = committed("link_sweep.csv");
    assert_eq!(fresh.lines().count(), old.lines().count());
    for (a, b) in fresh.lines().zip(old.lines()).skip(1) {
        for (x, y) in a.split(',').zip(b.split(',')) {
            let (x, y): (f64, f64) = (x.parse().unwrap(), y.parse().unwrap());
            assert!((x - y).abs() <= 1e-9 * y.abs().max(1.0), "{x} vs {y}");
        }
    }
    std::fs::remove_dir_all(dir).unwrap();
}
