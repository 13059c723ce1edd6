//! `pkm lobes`: bad input is refused with an error naming the option (exit 2, no
//! panic); the JSON, CSV and PNG outputs of the 1-DOF benchmark of Insperger & Stépán.

mod common;

use common::{assert_named_errors, assert_png, pkm_ok, temp_dir};

const MODE: &str = "922:0.011:1.340e6";

#[test]
fn bad_lobes_options_are_named() {
    assert_named_errors(&[
        (&["lobes"], "--modes-x"),
        (&["lobes", "--modes-x", "922:0.011:-1.34e6"], "--modes-x"),
        (&["lobes", "--modes-y", "922:-0.01:1.34e6"], "--modes-y"),
        (&["lobes", "--modes-z", "0:0.01:1.34e6"], "--modes-z"),
        (&["lobes", "--modes-x", "922:0.011"], "--modes-x"),
        (&["lobes", "--modes-x", "922:0.011:1e6,x:1:2"], "--modes-x"),
        (&["lobes", "--modes-x", MODE, "--teeth", "0"], "--teeth"),
        (&["lobes", "--modes-x", MODE, "--teeth", "-2"], "--teeth"),
        (
            &["lobes", "--modes-x", MODE, "--immersion", "0"],
            "--immersion",
        ),
        (
            &["lobes", "--modes-x", MODE, "--immersion", "1.2"],
            "--immersion",
        ),
        (
            &["lobes", "--modes-x", MODE, "--rpm", "5000:1000:10"],
            "--rpm",
        ),
        (
            &["lobes", "--modes-x", MODE, "--rpm", "5000:6000:0"],
            "--rpm",
        ),
        (&["lobes", "--modes-x", MODE, "--rpm", "5000:6000"], "--rpm"),
        (&["lobes", "--modes-x", MODE, "--rpm", "a:6000:3"], "--rpm"),
        (&["lobes", "--modes-x", MODE, "--rpm", "-5:6000:3"], "--rpm"),
        (&["lobes", "--modes-x", MODE, "--method", "zoa"], "--method"),
        (&["lobes", "--modes-x", MODE, "--up", "--down"], "--up"),
        (&["lobes", "--modes-x", MODE, "--steps", "0"], "--steps"),
        (
            &["lobes", "--modes-x", MODE, "--depth-max", "-1"],
            "--depth-max",
        ),
        (&["lobes", "--modes-x", MODE, "--kt", "0"], "--kt"),
        (&["lobes", "--modes-x", MODE, "--helix", "95"], "--helix"),
        (&["lobes", "--modes-x", MODE, "--bogus", "1"], "--bogus"),
    ]);
}

/// The brief's example on a coarse speed grid: one object per method with the four
/// arrays; the lowest semi-discretisation lobe is near the zero-order minimum
/// 8kζ(1+ζ)/(N K_rc) = 0.298 mm of this slot (0.32 mm at m = 40, benchmarks.rs).
#[test]
fn lobes_json_of_the_benchmark() {
    let out = pkm_ok(&[
        "lobes",
        "--modes-x",
        MODE,
        "--teeth",
        "2",
        "--kt",
        "6e8",
        "--kr",
        "2e8",
        "--immersion",
        "1",
        "--down",
        "--rpm",
        "5000:25000:41",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    for key in ["zoa", "sd"] {
        for field in ["rpm", "a_lim_m", "chatter_hz", "kind"] {
            assert_eq!(v[key][field].as_array().unwrap().len(), 41, "{key}.{field}");
        }
    }
    let min = |key: &str| {
        v[key]["a_lim_m"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|x| x.as_f64())
            .fold(f64::INFINITY, f64::min)
    };
    let (z, s) = (min("zoa"), min("sd"));
    assert!((z - 2.98e-4).abs() < 0.02 * 2.98e-4, "zoa min {z}");
    assert!(s > 2.9e-4 && s < 3.6e-4, "sd min {s}");
    assert!(
        v["sd"]["kind"]
            .as_array()
            .unwrap()
            .iter()
            .all(|k| k == "hopf" || k == "flip")
    );
}

#[test]
fn lobes_csv_and_png() {
    let dir = temp_dir("lobes");
    let d = dir.to_str().unwrap();
    let out = pkm_ok(&[
        "lobes",
        "--modes-x",
        MODE,
        "--modes-y",
        MODE,
        "--kt",
        "6e8",
        "--kr",
        "2e8",
        "--immersion",
        "0.05",
        "--rpm",
        "15000:20000:11",
        "--method",
        "fd",
        "--out",
        d,
    ]);
    assert!(out.contains("lobes.csv"), "{out}");
    let csv = std::fs::read_to_string(dir.join("lobes.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(
        lines[0],
        "rpm,a_lim_zoa_m,a_lim_fd_m,chatter_zoa_hz,chatter_fd_hz,kind_zoa,kind_fd"
    );
    assert_eq!(lines.len(), 12);
    assert!(lines[1..].iter().all(|l| l.split(',').count() == 7));
    assert_png(&dir, "lobes.png");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `--multiplier-at`: at depth 0 the critical multiplier is the structure's free decay
/// over a tooth period, |μ| = exp(−ζ ω_n τ) (closed form, τ = 60/(N n)); at 0.99 and
/// 1.01 a_lim of the same speed it straddles the unit circle; a negative depth is
/// refused with the option named.
#[test]
fn lobes_multiplier_at_a_depth() {
    let n = 9000.0_f64;
    let run = |depth: f64| -> serde_json::Value {
        let out = pkm_ok(&[
            "lobes",
            "--modes-x",
            MODE,
            "--rpm",
            &format!("{n}:{n}:1"),
            "--multiplier-at",
            &format!("{depth}"),
            "--json",
        ]);
        serde_json::from_str(&out).unwrap()
    };
    let v = run(0.0);
    let abs0 = v["multiplier"]["abs"][0].as_f64().unwrap();
    let tau = 60.0 / (2.0 * n);
    let expect = (-0.011 * 2.0 * std::f64::consts::PI * 922.0 * tau).exp();
    assert!((abs0 - expect).abs() < 1e-9, "{abs0} vs {expect}");
    let a_lim = v["sd"]["a_lim_m"][0].as_f64().unwrap();
    let below = run(0.99 * a_lim)["multiplier"]["abs"][0].as_f64().unwrap();
    let above = run(1.01 * a_lim)["multiplier"]["abs"][0].as_f64().unwrap();
    assert!(
        below < 1.0 && above > 1.0,
        "{below} {above} at a_lim {a_lim}"
    );
    assert_named_errors(&[(
        &["lobes", "--modes-x", MODE, "--multiplier-at", "-1e-3"],
        "--multiplier-at",
    )]);
}
