//! Documentation checks, not verification: the README's figures (tests/readme/) are
//! what the commands it names produce on this code (regenerated and compared, so they
//! compare the code with its own earlier output). What the figures are checked against
//! is in the verification tests (cli_*, frf, machine_*, cross_check_fe).

mod common;

use common::{committed, pkm_ok as pkm};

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

#[test]
fn machine_modes_table_is_current() {
    // Numbers to 1e-6 relative: the modal analysis uses finite differences.
    common::assert_same_text(
        &pkm(&["machine-modes"]),
        &committed("machine_modes.txt"),
        1e-6,
    );
}
