//! The whole-machine finite-element commands of `pkm`, run as a user would.

mod common;

use common::{assert_named_errors, assert_png, json, pkm, temp_dir};

fn frequencies(v: &serde_json::Value) -> Vec<f64> {
    v["modes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["frequency_hz"].as_f64().unwrap())
        .collect()
}

/// Link mass ρAL of Table 1 (kg).
const LINK_MASS: f64 = 0.1588200750095784;

#[test]
fn fe_modes_json_has_the_documented_shape() {
    let v = json(&["fe-modes", "--json", "--modes", "6"]);
    assert_eq!(v["E"], 205e9);
    assert_eq!(v["elements"], 16);
    assert_eq!(v["axially_rigid"], false);
    assert_eq!(v["servo"], false);
    assert!((v["platform_mass"].as_f64().unwrap() - 0.158).abs() < 1e-15);
    let r = v["mass_ratio"].as_f64().unwrap();
    assert!((r - 0.158 / (3.0 * LINK_MASS)).abs() < 1e-12);
    assert!((v["q_a"][0].as_f64().unwrap() - 30f64.to_radians()).abs() < 1e-15);
    assert!((v["q_a"][3].as_f64().unwrap() - 0.164).abs() < 1e-15);
    let f = frequencies(&v);
    assert_eq!(f.len(), 6);
    assert!(f.windows(2).all(|w| w[0] <= w[1]));
    // Table 1: three out-of-plane platform modes near 98–209 Hz, then in-plane.
    assert!((90.0..110.0).contains(&f[0]), "{f:?}");
    let modes = v["modes"].as_array().unwrap();
    assert_eq!(modes[0]["class"]["kind"], "out-of-plane");
    assert_eq!(modes[3]["class"]["kind"], "in-plane");
    assert_eq!(modes[0]["index"], 1);
    let links = modes[0]["class"]["links"].as_array().unwrap();
    assert_eq!(links.len(), 3);
    assert!(links[0]["out_of_plane"].as_f64().unwrap() > 0.5);
    assert!(modes[0]["class"]["platform_kinetic"].as_f64().unwrap() > 0.3);
}

#[test]
fn options_reach_the_model() {
    let v = json(&[
        "fe-modes",
        "--json",
        "--elements",
        "6",
        "--mass-ratio",
        "2",
        "--E",
        "200e9",
        "--pose",
        "30,140,280,0.17,0.165,0.165",
    ]);
    assert_eq!(v["elements"], 6);
    assert_eq!(v["E"], 200e9);
    assert!((v["platform_mass"].as_f64().unwrap() - 6.0 * LINK_MASS).abs() < 1e-12);
    assert!((v["q_a"][3].as_f64().unwrap() - 0.17).abs() < 1e-15);
    let p = json(&["fe-modes", "--json", "--platform-mass", "0.5"]);
    assert_eq!(p["platform_mass"], 0.5);
    // A heavier platform lowers the first mode.
    assert!(frequencies(&p)[0] < frequencies(&json(&["fe-modes", "--json"]))[0]);
    let rigid = json(&["fe-modes", "--json", "--axially-rigid"]);
    assert_eq!(rigid["axially_rigid"], true);
    let flex = json(&["fe-modes", "--json"]);
    assert_eq!(
        flex["reduced_dofs"].as_u64().unwrap() - rigid["reduced_dofs"].as_u64().unwrap(),
        3 * 16
    );
}

#[test]
fn servo_gives_six_low_rigid_body_modes() {
    let v = json(&["fe-modes", "--json", "--servo", "--elements", "8"]);
    assert_eq!(v["servo"], true);
    let modes = v["modes"].as_array().unwrap();
    for m in &modes[..6] {
        assert_eq!(m["class"]["kind"], "servo");
        let f = m["frequency_hz"].as_f64().unwrap();
        assert!((33.0..40.0).contains(&f), "{f}");
    }
    assert_eq!(modes[6]["class"]["kind"], "out-of-plane");
}

#[test]
fn fe_modes_table_lists_frequencies_and_kinds() {
    let (code, out, err) = pkm(&["fe-modes", "--modes", "9"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("16 elements/link") && out.contains("actuators locked"));
    assert!(out.contains("platform KE"));
    let rows: Vec<&str> = out
        .lines()
        .filter(|l| {
            l.split_whitespace()
                .next()
                .is_some_and(|w| w.parse::<usize>().is_ok())
        })
        .collect();
    assert_eq!(rows.len(), 9, "{out}");
    assert!(rows[0].contains("out-of-plane") && rows[3].contains("in-plane"));
}

#[test]
fn fe_convergence_prints_every_mesh() {
    let (code, out, err) = pkm(&["fe-convergence", "--elements", "2,4,8", "--modes", "3"]);
    assert_eq!(code, 0, "{err}");
    for n in ["n = 2", "n = 4", "n = 8", "order"] {
        assert!(out.contains(n), "{n} missing in\n{out}");
    }
    let v = json(&[
        "fe-convergence",
        "--elements",
        "2,4",
        "--modes",
        "2",
        "--json",
    ]);
    assert_eq!(v["elements"], serde_json::json!([2, 4]));
    let f = v["frequencies"].as_array().unwrap();
    assert!(f[1][0].as_f64().unwrap() <= f[0][0].as_f64().unwrap());
}

#[test]
fn shape_study_writes_csv_plots_and_table() {
    let dir = temp_dir("shape-study");
    let (code, out, err) = pkm(&[
        "shape-study",
        "--points",
        "3",
        "--elements",
        "4",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("shape_study.csv"));
    let csv = std::fs::read_to_string(dir.join("shape_study.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4);
    let md = std::fs::read_to_string(dir.join("table2.md")).unwrap();
    assert!(md.contains("E = 200 GPa") && md.contains("## Table 2: ours beside the paper's"));
    for png in ["shape_study_out_of_plane.png", "shape_study_in_plane.png"] {
        assert_png(&dir, png);
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn bad_input_gets_a_named_error_and_non_zero_exit() {
    let cases: &[(&[&str], &str)] = &[
        (&["fe-modes", "--elements", "0"], "--elements"),
        (&["fe-modes", "--elements", "65"], "--elements"),
        (&["fe-modes", "--elements", "x"], "--elements"),
        (&["fe-modes", "--pose", "30,140,280"], "--pose"),
        (
            &["fe-modes", "--pose", "30,140,280,a,0.163,0.163"],
            "--pose",
        ),
        (
            &["fe-modes", "--pose", "30,140,280,nan,0.163,0.163"],
            "--pose",
        ),
        (&["fe-modes", "--mass-ratio", "-1"], "--mass-ratio"),
        (&["fe-modes", "--platform-mass", "0"], "--platform-mass"),
        (
            &["fe-modes", "--mass-ratio", "1", "--platform-mass", "1"],
            "--platform-mass",
        ),
        (&["fe-modes", "--E", "0"], "link.E"),
        (&["fe-modes", "--E", "inf"], "--E"),
        (&["fe-modes", "--modes", "0"], "--modes"),
        (&["fe-modes", "--bogus", "1"], "--bogus"),
        (&["fe-modes", "--servo=1"], "--servo"),
        (&["fe-convergence", "--elements", "8,4"], "--elements"),
        (&["fe-convergence", "--elements", "2,x"], "--elements"),
        (&["shape-study"], "--out"),
        (&["shape-study", "--from", "0", "--out", "/tmp/x"], "--from"),
        (
            &["shape-study", "--points", "1", "--out", "/tmp/x"],
            "--points",
        ),
        (
            &["shape-study", "--elements", "0", "--out", "/tmp/x"],
            "--elements",
        ),
    ];
    assert_named_errors(cases);
    // An unreachable pose is a kinematics error (exit 1), not a panic.
    let (code, _, err) = pkm(&["fe-modes", "--pose", "30,140,280,0.164,0.163,0.9"]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("kinematics") && !err.contains("panicked"),
        "{err}"
    );
}
