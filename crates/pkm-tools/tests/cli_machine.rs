//! The whole-machine commands of `pkm` refuse bad input with a named error and exit 2
//! (parameters) or 1 (a pose the kinematics cannot solve), never a panic.

mod common;

use common::{assert_named_errors, pkm};

#[test]
fn bad_machine_options_are_named() {
    assert_named_errors(&[
        (&["machine-modes", "--modes", "7"], "modes"),
        (
            &["machine-modes", "--pose", "30,140,280,0.164,0.163"],
            "--pose",
        ),
        (
            &["machine-modes", "--pose", "30,140,280,0.164,0.163,nan"],
            "--pose",
        ),
        (&["machine-modes", "--mass-ratio", "-1"], "--mass-ratio"),
        (&["machine-modes", "--zeta", "1.5"], "damping.zeta"),
        (
            &["machine-modes", "--out-of-plane", "pinned-pinned"],
            "shape.out_of_plane",
        ),
        (
            &[
                "machine-modes",
                "--in-plane",
                "pinned-pinned:1,fixed-mass:1",
            ],
            "shape set",
        ),
        (
            &["simulate", "--method", "euler", "--out", "/tmp/x"],
            "--method",
        ),
        (
            &["simulate", "--rtol", "0", "--out", "/tmp/x"],
            "solver.rtol",
        ),
        (
            &[
                "simulate",
                "--refresh-distance",
                "-1",
                "--method",
                "linearized",
                "--out",
                "/tmp/x",
            ],
            "solver.refresh_distance",
        ),
        (&["simulate", "--case", "3z", "--out", "/tmp/x"], "--case"),
        (&["simulate"], "--out"),
    ]);
}

#[test]
fn an_unreachable_pose_is_a_kinematics_error() {
    let (code, _, err) = pkm(&["machine-modes", "--pose", "30,140,280,0.164,0.163,0.6"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("kinematics") && err.contains("q_a"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
