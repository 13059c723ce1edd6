//! The single-link study commands of `pkm`, run as a user would.

mod common;

use common::{assert_named_errors, assert_png, pkm, temp_dir};

#[test]
fn link_modes_json_has_the_documented_shape() {
    let (code, out, err) = pkm(&[
        "link-modes",
        "--E",
        "200e9",
        "--mass-ratio",
        "0.5",
        "--modes",
        "3",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["E"], 200e9);
    assert_eq!(v["mass_ratio"], 0.5);
    assert!((v["tip_mass"].as_f64().unwrap() - 0.5 * 0.1588200750095784).abs() < 1e-12);
    let fams = v["families"].as_object().unwrap();
    assert_eq!(fams.len(), 8);
    let fp = fams["fixed-pinned"].as_array().unwrap();
    assert_eq!(fp.len(), 3);
    assert!((fp[0].as_f64().unwrap() - 1170.3).abs() / 1170.3 < 1e-3);
    let fe = v["fe_reference"].as_object().unwrap();
    let fm = fams["fixed-mass"].as_array().unwrap();
    for (a, b) in fm.iter().zip(fe["fixed"].as_array().unwrap()) {
        assert!((a.as_f64().unwrap() - b.as_f64().unwrap()).abs() / b.as_f64().unwrap() < 1e-4);
    }
}

#[test]
fn platform_mass_sets_the_mass_ratio() {
    let (code, out, _) = pkm(&["link-modes", "--platform-mass", "0.3177", "--json"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let r = v["mass_ratio"].as_f64().unwrap();
    assert!((r - 0.3177 / (3.0 * 0.1588200750095784)).abs() < 1e-12);
}

#[test]
fn table_output_lists_every_family() {
    let (code, out, _) = pkm(&["link-modes"]);
    assert_eq!(code, 0);
    for f in [
        "pinned-free",
        "pinned-pinned",
        "pinned-fixed",
        "pinned-mass",
        "fixed-free",
        "fixed-pinned",
        "fixed-fixed",
        "fixed-mass",
        "FE reference",
    ] {
        assert!(out.contains(f), "{f} missing in\n{out}");
    }
}

#[test]
fn sweep_writes_csv_and_plots() {
    let dir = temp_dir("sweep");
    let (code, _, err) = pkm(&[
        "sweep",
        "--from",
        "0.01",
        "--to",
        "10",
        "--points",
        "5",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let csv = std::fs::read_to_string(dir.join("link_sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 6);
    for png in ["fig5_out_of_plane.png", "fig6_in_plane.png"] {
        assert_png(&dir, png);
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn recommend_switches_the_second_out_of_plane_shape() {
    let (_, lo, _) = pkm(&["recommend", "--mass-ratio", "1"]);
    assert!(lo.contains("fixed-mass:1,fixed-mass:2"), "{lo}");
    let (_, hi, _) = pkm(&["recommend", "--mass-ratio", "50", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&hi).unwrap();
    assert_eq!(v["out_of_plane_set"], "fixed-mass:1,fixed-pinned:1");
    assert_eq!(v["modes"][1]["paper_error_pct"], 5.2);
}

#[test]
fn bad_input_gets_a_named_error_and_non_zero_exit() {
    let cases: &[(&[&str], &str)] = &[
        (&["link-modes", "--mass-ratio", "-1"], "-1"),
        (&["link-modes", "--E", "0"], "link.E"),
        (&["link-modes", "--E", "nan"], "--E"),
        (&["link-modes", "--tip-inertia", "-0.5"], "tip inertia"),
        (&["link-modes", "--modes", "7"], "modes"),
        (&["link-modes", "--modes", "0"], "modes"),
        (&["link-modes", "--modes", "two"], "--modes"),
        (
            &["link-modes", "--mass-ratio", "1", "--platform-mass", "1"],
            "--platform-mass",
        ),
        (&["link-modes", "--bogus", "1"], "--bogus"),
        (&["sweep", "--from", "0", "--out", "/tmp/x"], "--from"),
        (&["sweep"], "--out"),
        (&["recommend", "--mass-ratio", "inf"], "--mass-ratio"),
        (&["frobnicate"], "frobnicate"),
    ];
    assert_named_errors(cases);
}
