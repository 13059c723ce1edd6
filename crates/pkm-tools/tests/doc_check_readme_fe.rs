//! Documentation checks, not verification: the README's whole-machine FE tables and
//! figures (tests/readme/) are what the commands it names produce on this code
//! (regenerated and compared with the committed copies). The FE model is verified in
//! cli_fe and cross_check_fe.

mod common;

use common::{assert_png, assert_same_text, committed, pkm_ok, temp_dir};
use pkm_core::dynamics::MachineParameters;
use pkm_tools::study::cross_check::cross_check;

#[test]
fn fe_modes_table_is_current() {
    assert_same_text(&pkm_ok(&["fe-modes"]), &committed("fe_modes.txt"), 1e-6);
}

#[test]
fn convergence_table_is_current() {
    assert_same_text(
        &pkm_ok(&["fe-convergence"]),
        &committed("fe_convergence.txt"),
        1e-6,
    );
}

#[test]
fn shape_study_is_current() {
    let dir = temp_dir("readme-shape-study");
    pkm_ok(&["shape-study", "--out", dir.to_str().unwrap()]);
    let read = |n: &str| std::fs::read_to_string(dir.join(n)).unwrap();
    assert_same_text(&read("table2.md"), &committed("table2.md"), 1e-6);
    let (fresh, old) = (read("shape_study.csv"), committed("shape_study.csv"));
    assert_eq!(fresh.lines().count(), old.lines().count());
    assert_eq!(fresh.lines().next(), old.lines().next());
    for (a, b) in fresh.lines().zip(old.lines()).skip(1) {
        for (x, y) in a.split(',').zip(b.split(',')) {
            let (x, y): (f64, f64) = (x.parse().unwrap(), y.parse().unwrap());
            // Six decimals are written: allow a flip of the last one.
            assert!((x - y).abs() <= 2e-6 * y.abs().max(1.0), "{x} vs {y}");
        }
    }
    for png in ["shape_study_out_of_plane.png", "shape_study_in_plane.png"] {
        assert_png(&dir, png);
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn cross_check_table_is_current() {
    // `pkm cross-check > tests/readme/cross_check.txt`
    let c = cross_check(&MachineParameters::default()).unwrap();
    let committed = committed("cross_check.txt");
    let table = &committed[committed.find("| mode |").expect("table")..];
    assert_same_text(&c.table(18), table, 1e-6);
}
