//! `pkm frf` run as a user would: the CSV, PNG and JSON it writes, their agreement with
//! each other and with `pkm machine-modes`, and named errors for bad options.

mod common;

use common::{assert_named_errors, assert_png, f64s, json, pkm, temp_dir};

#[test]
fn csv_png_and_json_agree_and_have_the_documented_shape() {
    let dir = temp_dir("frf");
    let d = dir.to_str().unwrap();
    let v = json(&[
        "frf", "--json", "--points", "50", "--from", "20", "--to", "2000", "--out", d,
    ]);
    // CSV: frequency then re, im of G_ij for i, j = x, y, z (row-major): 19 columns.
    let csv = std::fs::read_to_string(dir.join("frf.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header.len(), 19);
    assert_eq!(header[0], "frequency_hz");
    assert_eq!(header[1], "G_xx_re_m_per_N");
    assert_eq!(header[4], "G_xy_im_m_per_N");
    assert_eq!(header[18], "G_zz_im_m_per_N");
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 50);
    assert_png(&dir, "frf.png");
    // Log grid 20 .. 2000 Hz.
    let f = f64s(&v["frequency_hz"]);
    assert_eq!(f.len(), 50);
    assert!((f[0] - 20.0).abs() < 1e-12 && (f[49] - 2000.0).abs() < 1e-12);
    assert!((f[1] / f[0] - 100f64.powf(1.0 / 49.0)).abs() < 1e-12);
    // JSON and CSV hold the same receptance.
    for (k, row) in rows.iter().enumerate() {
        assert!((row[0] - f[k]).abs() <= 1e-8 * f[k]);
        for i in 0..3 {
            for j in 0..3 {
                let re = v["receptance"]["re"][k][i][j].as_f64().unwrap();
                let im = v["receptance"]["im"][k][i][j].as_f64().unwrap();
                let c = 1 + 2 * (3 * i + j);
                assert!(
                    (row[c] - re).abs() <= 1e-11 * re.abs().max(1e-12),
                    "{k} {i}{j}"
                );
                assert!((row[c + 1] - im).abs() <= 1e-11 * im.abs().max(1e-12));
            }
        }
    }
    // G(0): 10.4 µm/N along x with the default servo (MILLING.md Sec. 2), symmetric.
    let g0 = &v["static_compliance"];
    assert!(
        (g0[0][0].as_f64().unwrap() * 1e6 - 10.4).abs() < 0.05,
        "{g0}"
    );
    for i in 0..3 {
        for j in 0..3 {
            let (a, b) = (g0[i][j].as_f64().unwrap(), g0[j][i].as_f64().unwrap());
            assert!((a - b).abs() <= 1e-12 * a.abs().max(1e-12));
        }
    }
    assert_eq!(v["condition"], "servo");
    // One mode per pair: 18 at p = 2 with the servo, the frequencies of machine-modes.
    let modes = v["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 18);
    let mm = json(&["machine-modes", "--json"]);
    for (ours, theirs) in modes.iter().zip(mm["servo"]["modes"].as_array().unwrap()) {
        let (a, b) = (
            ours["frequency_hz"].as_f64().unwrap(),
            theirs["frequency_hz"].as_f64().unwrap(),
        );
        assert!((a - b).abs() < 1e-6 * b, "{a} vs {b}");
        assert_eq!(ours["kind"], theirs["kind"]);
        assert_eq!(ours["residue"]["re"].as_array().unwrap().len(), 3);
        assert_eq!(ours["modal_stiffness"].as_array().unwrap().len(), 3);
    }
    // State space: every mode below the 2 kHz cut-off (15 modes, 30 states).
    let ss = &v["state_space"];
    assert_eq!(ss["states"], 30);
    assert_eq!(ss["truncated"], 3);
    assert_eq!(ss["a"].as_array().unwrap().len(), 30);
    assert_eq!(ss["a"][0].as_array().unwrap().len(), 30);
    assert_eq!(ss["b"][0].as_array().unwrap().len(), 3);
    assert_eq!(ss["c"].as_array().unwrap().len(), 3);
    assert_eq!(ss["c"][0].as_array().unwrap().len(), 30);
    assert_eq!(ss["residual_included"], false);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn text_report_lists_the_static_compliance_and_the_mode_table() {
    let (code, out, err) = pkm(&["frf", "--points", "20"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("static compliance G(0) [µm/N]"), "{out}");
    assert!(out.contains("10.39"), "{out}");
    assert!(
        out.contains("k_x [N/m]") && out.contains("out-of-plane link 1"),
        "{out}"
    );
    assert!(out.contains("36 states (18 modes"), "{out}");
}

#[test]
fn servo_off_locks_the_actuators_and_linear_spacing_includes_zero() {
    let v = json(&[
        "frf",
        "--json",
        "--servo",
        "off",
        "--spacing",
        "linear",
        "--from",
        "0",
        "--to",
        "100",
        "--points",
        "11",
        "--cutoff",
        "500",
        "--residual",
    ]);
    assert_eq!(v["condition"], "locked");
    let f = f64s(&v["frequency_hz"]);
    assert_eq!(f, (0..11).map(|k| 10.0 * k as f64).collect::<Vec<_>>());
    // Link elasticity alone: 1.73 µm/N along x (MILLING.md: 1.7 of the 10.4 µm/N).
    let g0 = v["static_compliance"][0][0].as_f64().unwrap();
    assert!((g0 * 1e6 - 1.73).abs() < 0.01, "{g0}");
    // At 0 Hz the receptance is G(0).
    assert!((v["receptance"]["re"][0][0][0].as_f64().unwrap() - g0).abs() < 1e-12 * g0);
    assert_eq!(v["modes"].as_array().unwrap().len(), 12);
    // Cut-off 500 Hz keeps the three out-of-plane modes near 98-209 Hz; the residual is in D.
    assert_eq!(v["state_space"]["states"], 6);
    assert_eq!(v["state_space"]["residual_included"], true);
    let d00 = v["state_space"]["d"][0][0].as_f64().unwrap();
    assert_eq!(d00, v["state_space"]["residual"][0][0].as_f64().unwrap());
    assert!(d00 > 0.0 && d00 < g0);
}

#[test]
fn bad_frf_options_are_named() {
    assert_named_errors(&[
        (&["frf", "--from", "-5"], "--from"),
        (&["frf", "--from", "100", "--to", "10"], "empty"),
        (&["frf", "--from", "10", "--to", "10"], "--to"),
        (&["frf", "--from", "0"], "--from"),
        (&["frf", "--points", "1"], "--points"),
        (&["frf", "--points", "-3"], "--points"),
        (&["frf", "--spacing", "cubic"], "--spacing"),
        (&["frf", "--servo", "maybe"], "--servo"),
        (&["frf", "--servo", "on", "--no-servo"], "--servo"),
        (&["frf", "--cutoff", "-1"], "--cutoff"),
        (&["frf", "--to", "inf"], "--to"),
        (&["frf", "--undeformed-start"], "--undeformed-start"),
        (&["frf", "--kp-theta", "-1"], "servo.Kp_theta"),
        (&["frf", "--zeta", "1.5"], "damping.zeta"),
        (&["frf", "--bogus", "1"], "--bogus"),
    ]);
}

#[test]
fn an_unreachable_pose_is_a_kinematics_error() {
    let (code, _, err) = pkm(&["frf", "--pose", "30,140,280,0.164,0.163,0.6"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("kinematics"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
