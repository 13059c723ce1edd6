//! `pkm workspace-map` run as a user would: at the q0 tooltip it equals `pkm machine-modes`,
//! `pkm frf` and `pkm lobes --machine`; its pose is the rigid inverse kinematics (checked
//! by the forward kinematics); its stiffness equals an independent Newton static solve
//! under ±1 N tool loads; unreachable points are marked; bad grids are named errors;
//! threads do not change the result.

mod common;

use common::static_load::static_compliance;
use common::{assert_named_errors, assert_png, f64s, json, temp_dir};
use pkm_core::dynamics::{MachineModel, MachineParameters};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn at_the_q0_tooltip_it_equals_machine_modes_frf_and_lobes() {
    let grid = ["--points", "300", "--zeta", "0.02"];
    let mut args = vec!["workspace-map", "--json", "--rpm", "9000:11000:3"];
    args.extend(grid);
    let w = json(&args);
    let p = &w["points"][0];
    assert_eq!(w["points"].as_array().unwrap().len(), 1);
    assert_eq!(p["status"], "ok");
    let m = json(&["machine-modes", "--json", "--zeta", "0.02"]);
    let mut worst = 0.0f64;
    for (key, which) in [("f_locked_hz", "locked"), ("f_servo_hz", "servo")] {
        let f = f64s(&p[key]);
        assert_eq!(f.len(), 3);
        for (k, fk) in f.iter().enumerate() {
            let r = m[which]["modes"][k]["frequency_hz"].as_f64().unwrap();
            worst = worst.max(rel(*fk, r));
        }
    }
    let mut fa = vec!["frf", "--json"];
    fa.extend(grid);
    let f = json(&fa);
    let (re, im) = (&f["receptance"]["re"], &f["receptance"]["im"]);
    for j in 0..3 {
        for i in 0..3 {
            let g = f["static_compliance"][i][j].as_f64().unwrap();
            worst = worst.max(rel(p["static_compliance"][i][j].as_f64().unwrap(), g));
        }
        let k = p["stiffness_n_per_m"][j].as_f64().unwrap();
        worst = worst.max(rel(k, 1.0 / f["static_compliance"][j][j].as_f64().unwrap()));
        let peak = (0..300)
            .map(|n| {
                let (a, b) = (re[n][j][j].as_f64().unwrap(), im[n][j][j].as_f64().unwrap());
                a.hypot(b)
            })
            .fold(0.0, f64::max);
        worst = worst.max(rel(p["peak_compliance_m_per_n"][j].as_f64().unwrap(), peak));
    }
    let l = json(&[
        "lobes",
        "--machine",
        "--json",
        "--zeta",
        "0.02",
        "--rpm",
        "9000:11000:3",
    ]);
    let sd = f64s(&l["sd"]["a_lim_m"])
        .into_iter()
        .fold(f64::INFINITY, f64::min);
    let zoa = f64s(&l["zoa"]["a_lim_m"])
        .into_iter()
        .fold(f64::INFINITY, f64::min);
    let a = p["lobes"]["a_lim_m"].as_f64().unwrap();
    let az = p["lobes"]["zoa_a_lim_m"].as_f64().unwrap();
    println!(
        "q0: f_locked {:?} f_servo {:?}; k = {:?} N/m; a_lim {a:.6e} (lobes {sd:.6e}); \
         worst relative difference {worst:.2e}",
        p["f_locked_hz"], p["f_servo_hz"], p["stiffness_n_per_m"]
    );
    assert!(worst < 1e-12, "{worst}");
    assert!(
        rel(a, sd) < 1e-12 && rel(az, zoa) < 1e-12,
        "{a} {sd} {az} {zoa}"
    );
    // MILLING.md Sec. 2: 10.4 µm/N along x with the default servo.
    assert!((1e6 / p["stiffness_n_per_m"][0].as_f64().unwrap() - 10.4).abs() < 0.05);
}

#[test]
fn the_pose_is_the_inverse_kinematics_and_the_stiffness_a_static_solve() {
    let offset = [0.004, -0.003, 0.002];
    let w = json(&[
        "workspace-map",
        "--json",
        "--no-lobes",
        "--x",
        "0.004:0.004:1",
        "--y",
        "-0.003:-0.003:1",
        "--plane-z",
        "0.002",
        "--points",
        "20",
    ]);
    let p = &w["points"][0];
    assert_eq!(p["status"], "ok", "{p}");
    let q: Vec<f64> = f64s(&p["q0"]);
    let mut params = MachineParameters::default();
    params.q0.copy_from_slice(&q);
    let model = MachineModel::new(params).unwrap();
    // Forward kinematics of the rigid mechanism at the pose: the commanded tooltip, and
    // the platform orientation of q0.
    let rigid_tool = |q: &[f64]| {
        let dep = model.rigid.forward_from_guess(q).unwrap();
        (model.rigid.tooltip(&dep), dep.orientation)
    };
    let (t, rot) = rigid_tool(&q);
    let (t0, rot0) = rigid_tool(&MachineParameters::default().q0);
    let o = f64s(&w["origin_tool_r"]);
    let ik_err = (0..3)
        .map(|k| (t[k] - t0[k] - offset[k]).abs().max((t0[k] - o[k]).abs()))
        .fold(0.0, f64::max);
    let turn = rot.angle_to(&rot0);
    let all: Vec<usize> = (0..model.dofs()).collect(); // the servo: every coordinate free
    let g = static_compliance(&model, &all);
    let k_fd: [f64; 3] = std::array::from_fn(|j| 1.0 / g[(j, j)]);
    let k = f64s(&p["stiffness_n_per_m"]);
    let err = (0..3).map(|j| rel(k[j], k_fd[j])).fold(0.0, f64::max);
    println!(
        "offset {offset:?}: IK error {ik_err:.2e} m, orientation change {turn:.2e} rad; \
         k = {k:?} N/m, static solve {k_fd:?}, max rel. difference {err:.2e}"
    );
    assert!(ik_err < 1e-12 && turn < 1e-12, "{ik_err} {turn}");
    assert!(err < 1e-5, "{k:?} vs {k_fd:?}");
}

#[test]
fn the_points_of_a_wide_grid_are_evaluated_or_near_a_singularity() {
    // ±20 mm: the points where the machine cannot be built are those near a singularity
    // of the rigid mechanism (pivot ratio of its constraint Jacobian below 2e-3, against
    // 3.1e-2 at q0; the static deflection under gravity diverges there); every other point
    // has values, its tooltip at the commanded one plus the static deflection under
    // gravity (≤ 10 µm within ±10 mm; it grows toward the singular poses, to 1.3 mm).
    let w = json(&[
        "workspace-map",
        "--json",
        "--no-lobes",
        "--x",
        "-0.02:0.02:9",
        "--y",
        "-0.02:0.02:9",
        "--points",
        "20",
        "--threads",
        "2",
    ]);
    let pts = w["points"].as_array().unwrap();
    assert_eq!(pts.len(), 81);
    let o = f64s(&w["origin_tool_r"]);
    let (mut worst, mut near, mut failed, mut ratios) = (0.0f64, 0.0f64, 0, Vec::new());
    for p in pts {
        if p["status"] == "failed" {
            failed += 1;
            let reason = p["reason"].as_str().unwrap();
            let tail = reason.split("pivot ratio ").nth(1).expect(reason);
            let here: f64 = tail.split(' ').next().unwrap().parse().unwrap();
            let at_q0: f64 = tail
                .split(", ")
                .nth(1)
                .unwrap()
                .split(' ')
                .next()
                .unwrap()
                .parse()
                .unwrap();
            assert!(here < 2e-3 && at_q0 > 3e-2, "{reason}");
            ratios.push(here);
            continue;
        }
        assert_eq!(p["status"], "ok", "{p}");
        let (t, off) = (f64s(&p["tool_r"]), f64s(&p["offset"]));
        let miss = (0..3)
            .map(|k| (t[k] - o[k] - off[k]).abs())
            .fold(0.0, f64::max);
        worst = worst.max(miss);
        if off.iter().all(|x| x.abs() <= 0.01 + 1e-12) {
            near = near.max(miss);
        }
        assert!(
            f64s(&p["stiffness_n_per_m"]).iter().all(|k| *k > 0.0),
            "{p}"
        );
    }
    println!(
        "81 points: {failed} failed (pivot ratios {ratios:?}), the others within {worst:.3e} m \
         of the commanded tooltip ({near:.3e} m within ±10 mm)"
    );
    assert!(failed <= 6, "{failed}");
    assert!(near < 1e-5 && worst < 2e-3, "{near} {worst}");
}

#[test]
fn unreachable_points_are_marked_and_bad_grids_named() {
    let w = json(&[
        "workspace-map",
        "--json",
        "--no-lobes",
        "--x",
        "0:0.3:2",
        "--points",
        "20",
    ]);
    let pts = w["points"].as_array().unwrap();
    assert_eq!(pts[0]["status"], "ok");
    assert_eq!(pts[1]["status"], "unreachable");
    assert!(
        pts[1]["reason"]
            .as_str()
            .unwrap()
            .contains("leaves the workspace"),
        "{}",
        pts[1]
    );
    assert!(pts[1]["stiffness_n_per_m"][0].is_null());
    assert_eq!(w["reachable"], 1);
    assert_named_errors(&[
        (
            &["workspace-map", "--plane-z", "-0.5", "--no-lobes"],
            "--plane-z",
        ),
        (&["workspace-map", "--x", "0:0.01:0"], "--x"),
        (&["workspace-map", "--y", "0.01:0:3"], "--y"),
        (&["workspace-map", "--x", "0:0.01:1"], "--x"),
        (&["workspace-map", "--x", "0:a:3"], "--x"),
        (&["workspace-map", "--box"], "--z"),
        (&["workspace-map", "--z", "0:0.01:2"], "--z"),
        (
            &["workspace-map", "--box", "--z", "0:0:1", "--plane-z", "0"],
            "--plane-z",
        ),
        (&["workspace-map", "--threads", "0"], "--threads"),
        (&["workspace-map", "--rpm", "100:50:3"], "--rpm"),
        (&["workspace-map", "--frequencies", "0"], "--frequencies"),
        (&["workspace-map", "--teeth", "0"], "--teeth"),
    ]);
}

#[test]
fn two_threads_equal_one_and_the_files_are_written() {
    let dir = temp_dir("workspace");
    let d = dir.to_str().unwrap();
    let base = [
        "workspace-map",
        "--json",
        "--x",
        "-0.004:0.004:3",
        "--y",
        "-0.004:0.004:3",
        "--points",
        "40",
        "--zeta",
        "0.02",
        "--rpm",
        "10000:12000:2",
        "--out",
        d,
    ];
    let mut one = base.to_vec();
    one.extend(["--threads", "1"]);
    let mut two = base.to_vec();
    two.extend(["--threads", "2"]);
    let a = json(&one);
    let b = json(&two);
    println!(
        "3x3 with lobes: {:.2} points/s on 1 thread, {:.2} on 2",
        a["points_per_second"], b["points_per_second"]
    );
    assert_eq!(a["points"], b["points"]);
    let pts = a["points"].as_array().unwrap();
    assert_eq!(pts.len(), 9);
    // Grid order: x fastest.
    assert_eq!(f64s(&pts[1]["offset"]), vec![0.0, -0.004, 0.0]);
    assert_eq!(f64s(&pts[3]["offset"]), vec![-0.004, 0.0, 0.0]);
    assert!(pts.iter().all(|p| p["status"] == "ok"));
    let csv = std::fs::read_to_string(dir.join("workspace.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 10);
    let header: Vec<&str> = lines[0].split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let row: Vec<&str> = lines[5].split(',').collect();
    let k_x: f64 = row[col("k_x_n_per_m")].parse().unwrap();
    assert!(rel(k_x, pts[4]["stiffness_n_per_m"][0].as_f64().unwrap()) < 1e-8);
    for png in [
        "f_servo.png",
        "f_locked.png",
        "stiffness.png",
        "peak_compliance.png",
        "a_lim.png",
    ] {
        assert_png(&dir, png);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
