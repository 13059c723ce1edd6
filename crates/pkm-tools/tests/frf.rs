//! The tool-point FRF (`dynamics::frf`) against independent references: the static
//! deflection of the nonlinear model under a unit tool load (Newton on Q − h = 0), the
//! damped modes of `dynamics::modal` (a separate eigen solve), the undamped mass-normalised
//! modes (generalized symmetric eigenproblem) for the modal stiffness, the partial-fraction
//! sum rules of the residues, and the symmetry of the receptance.

mod common;

use common::static_load::static_compliance;
use nalgebra::Matrix3;
use pkm_core::dynamics::frf::{C64, ResidualCorrection, ToolPointSystem};
use pkm_core::dynamics::modal::{ActuatorCondition, linearize};
use pkm_core::dynamics::{MachineModel, MachineParameters};
use pkm_core::mechanism::ACTUATED;

const TWO_PI: f64 = 2.0 * std::f64::consts::PI;

fn model(zeta: f64) -> MachineModel {
    let p = MachineParameters {
        damping_zeta: zeta,
        ..Default::default()
    };
    MachineModel::new(p).unwrap()
}

#[test]
fn static_compliance_equals_the_static_deflection_under_a_unit_tool_load() {
    let m = model(0.0);
    let n = m.dofs();
    for (condition, free) in [
        (ActuatorCondition::Servo, (0..n).collect::<Vec<_>>()),
        (ActuatorCondition::Locked, (ACTUATED..n).collect()),
    ] {
        let g0 = ToolPointSystem::new(&m, condition)
            .unwrap()
            .static_compliance()
            .unwrap();
        let fd = static_compliance(&m, &free);
        let err = (fd - g0).amax() / g0.amax();
        println!(
            "{condition:?}: G(0) [um/N] diag = ({:.5}, {:.5}, {:.5}); static solve ({:.5}, {:.5}, {:.5}); max rel. difference {err:.2e}",
            g0[(0, 0)] * 1e6,
            g0[(1, 1)] * 1e6,
            g0[(2, 2)] * 1e6,
            fd[(0, 0)] * 1e6,
            fd[(1, 1)] * 1e6,
            fd[(2, 2)] * 1e6
        );
        assert!(err < 1e-5, "{condition:?}: {g0} vs {fd}");
        if condition == ActuatorCondition::Servo {
            // MILLING.md Sec. 2: 10.4 µm/N along x with the default servo.
            assert!((g0[(0, 0)] * 1e6 - 10.4).abs() < 0.05, "{}", g0[(0, 0)]);
        }
    }
}

/// The maximum of |G_jj(ω)| near `f0` (Hz): dense sampling of ±`half` Hz, then golden
/// section on the best bracket.
fn peak_near(sys: &ToolPointSystem, j: usize, f0: f64, half: f64) -> f64 {
    let mag = |f: f64| sys.receptance(TWO_PI * f).unwrap()[(j, j)].norm();
    let samples = 400;
    let h = 2.0 * half / samples as f64;
    let (best, _) = (0..=samples)
        .map(|k| f0 - half + h * k as f64)
        .map(|f| (f, mag(f)))
        .fold((f0, 0.0), |b, x| if x.1 > b.1 { x } else { b });
    let (mut a, mut b) = (best - h, best + h);
    let r = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..80 {
        let (c, d) = (b - r * (b - a), a + r * (b - a));
        if mag(c) > mag(d) {
            b = d;
        } else {
            a = c;
        }
    }
    0.5 * (a + b)
}

#[test]
fn receptance_peaks_sit_at_the_damped_modes_of_machine_modes() {
    for zeta in [0.0, 0.02] {
        let m = model(zeta);
        let lin = linearize(&m).unwrap();
        let reference = lin.damped_modes(&m).unwrap();
        let sys = ToolPointSystem::from_linearization(&m, &lin, ActuatorCondition::Servo).unwrap();
        let modes = sys.modes().unwrap();
        assert_eq!(modes.modes.len(), reference.modes.len());
        let mut worst_pole = 0.0f64;
        let mut worst_peak = 0.0f64;
        let mut checked = 0;
        for (ours, theirs) in modes.modes.iter().zip(&reference.modes) {
            let d = (ours.frequency_hz - theirs.frequency_hz).abs() / theirs.frequency_hz;
            let dz = (ours.damping_ratio - theirs.damping_ratio).abs();
            worst_pole = worst_pole.max(d);
            // modal.rs takes the Schur eigenvalues of the unscaled first-order matrix
            // (about 1e-8 relative); ours are Newton-refined on the quadratic problem.
            assert!(d < 1e-7 && dz < 1e-7, "{ours:?} vs {theirs:?}");
            // The heavily damped servo modes (ζ ≈ 0.7) make no peak. Only at the default
            // (servo-only) damping are the link peaks isolated; with ζ = 0.02 neighbouring
            // modes merge (779/842/866 Hz) and the poles alone are compared.
            if ours.damping_ratio > 0.05 || zeta > 0.0 {
                continue;
            }
            // The direction in which the mode is seen most.
            let j = (0..3)
                .max_by(|&a, &b| {
                    ours.residue[(a, a)]
                        .norm()
                        .total_cmp(&ours.residue[(b, b)].norm())
                })
                .unwrap();
            let f = ours.frequency_hz;
            let z = ours.damping_ratio;
            let peak = peak_near(&sys, j, f, f * (3.0 * z + 2e-4));
            // A single mode peaks at f_n √(1 − 2ζ²); the other modes move it by less.
            let expected = theirs.frequency_hz * (1.0 - 2.0 * z * z).sqrt();
            let e = (peak - expected).abs() / expected;
            worst_peak = worst_peak.max(e);
            println!(
                "mode {:.3} Hz (ζ = {z:.5}): peak of |G_{j}{j}| at {peak:.3} Hz, \
                 f_n √(1 − 2ζ²) = {expected:.3} Hz, relative {e:.2e}",
                theirs.frequency_hz
            );
            assert!(e < 5e-4, "{peak} vs {expected}");
            checked += 1;
        }
        assert_eq!(checked, if zeta == 0.0 { 12 } else { 0 });
        println!(
            "zeta {zeta}: poles against modal::damped_modes {worst_pole:.2e}; peaks {worst_peak:.2e}"
        );
    }
}

#[test]
fn mode_sum_equals_the_direct_solve_and_the_residues_obey_the_sum_rules() {
    for (zeta, condition) in [
        (0.0, ActuatorCondition::Servo),
        (0.02, ActuatorCondition::Servo),
        (0.02, ActuatorCondition::Locked),
    ] {
        let m = model(zeta);
        let sys = ToolPointSystem::new(&m, condition).unwrap();
        let modes = sys.modes().unwrap();
        let full = modes.state_space(1e9, ResidualCorrection::None).unwrap();
        assert_eq!(full.truncated, 0);
        assert_eq!(full.states(), 2 * sys.dofs());
        let mut worst_sum = 0.0f64;
        let mut worst_ss = 0.0f64;
        let mut scale = 0.0f64;
        // Log grid plus points within 0.1 % of every natural frequency.
        let mut freqs: Vec<f64> = (0..400)
            .map(|k| 1.0 * 10f64.powf(4.0 * k as f64 / 399.0))
            .collect();
        freqs.extend(modes.modes.iter().map(|x| x.frequency_hz * 1.001));
        for f in freqs {
            let w = TWO_PI * f;
            let direct = sys.receptance(w).unwrap();
            scale = scale.max(direct.map(|v| v.norm()).max());
            worst_sum = worst_sum.max((modes.receptance(w) - direct).map(|v| v.norm()).max());
            worst_ss = worst_ss.max(
                (full.receptance(w).unwrap() - direct)
                    .map(|v| v.norm())
                    .max(),
            );
        }
        // Sum rules of the receptance, G(s) → J M⁻¹ Jᵀ / s² (Σ R = 0, Σ λR = J M⁻¹ Jᵀ),
        // and G(0) from the residues against the Cholesky solve.
        let mut s0 = Matrix3::<C64>::zeros();
        let mut s1 = Matrix3::<C64>::zeros();
        let mut g0 = Matrix3::<C64>::zeros();
        for x in &modes.modes {
            let pc = x.pole.conj();
            s0 += x.residue + x.residue.map(|v| v.conj());
            s1 += x.residue * x.pole + x.residue.map(|v| v.conj()) * pc;
            g0 += x.receptance_at(C64::new(0.0, 0.0));
        }
        let minv = sys.mass.clone().cholesky().unwrap().inverse();
        let jmj = &sys.tool_jacobian * minv * sys.tool_jacobian.transpose();
        let r_scale = s1.map(|v| v.norm()).max();
        let rule0 = s0.map(|v| v.norm()).max() / r_scale;
        let rule1 = (0..3)
            .flat_map(|r| (0..3).map(move |c| (r, c)))
            .map(|(r, c)| (s1[(r, c)] - C64::new(jmj[(r, c)], 0.0)).norm())
            .fold(0.0, f64::max)
            / jmj.amax();
        let static_err =
            (g0.map(|v| v.re) - modes.static_compliance).amax() / modes.static_compliance.amax();
        println!(
            "zeta {zeta} {condition:?}: mode sum vs direct {:.2e}, state space vs direct {:.2e} \
             (of max |G|); Σ R {rule0:.2e}, Σ λR vs J M⁻¹ Jᵀ {rule1:.2e}, G(0) {static_err:.2e}",
            worst_sum / scale,
            worst_ss / scale
        );
        assert!(worst_sum < 1e-9 * scale && worst_ss < 1e-9 * scale);
        assert!(rule0 < 1e-9 && rule1 < 1e-9 && static_err < 1e-9);
    }
}

#[test]
fn truncated_state_space_reproduces_the_receptance_below_the_cutoff() {
    let m = model(0.02);
    let sys = ToolPointSystem::new(&m, ActuatorCondition::Servo).unwrap();
    let modes = sys.modes().unwrap();
    // Cut-off 1 kHz: keeps the servo and link modes up to 866 Hz, drops 1259 .. 3168 Hz.
    let cutoff = 1000.0;
    let plain = modes.state_space(cutoff, ResidualCorrection::None).unwrap();
    let corrected = modes
        .state_space(cutoff, ResidualCorrection::Static)
        .unwrap();
    assert_eq!(plain.modes.len(), 12);
    assert_eq!(plain.truncated, 6);
    assert_eq!(plain.states(), 24);
    // Relative to |G| at each frequency, on 1 Hz .. f_max.
    let errors = |f_max: f64| -> ([f64; 2], [f64; 2]) {
        let mut worst = [0.0f64; 2];
        let mut first = [0.0f64; 2];
        for k in 0..300 {
            let f = 1.0 + (f_max - 1.0) * k as f64 / 299.0;
            let w = TWO_PI * f;
            let direct = sys.receptance(w).unwrap();
            let scale = direct.map(|v| v.norm()).max();
            for (i, ss) in [&plain, &corrected].iter().enumerate() {
                let e = (ss.receptance(w).unwrap() - direct).map(|v| v.norm()).max() / scale;
                worst[i] = worst[i].max(e);
                if k == 0 {
                    first[i] = e;
                }
            }
        }
        (worst, first)
    };
    let (half, at_one) = errors(0.5 * cutoff);
    let (most, _) = errors(0.8 * cutoff);
    let residual_share = plain.residual.amax() / modes.static_compliance.amax();
    println!(
        "cut-off {cutoff} Hz (24 states): max |ΔG|/|G| up to {} Hz {:.2e} without, {:.2e} with \
         the static residual; up to {} Hz {:.2e} / {:.2e}; at 1 Hz {:.2e} / {:.2e}; residual \
         {:.2e} of G(0)",
        0.5 * cutoff,
        half[0],
        half[1],
        0.8 * cutoff,
        most[0],
        most[1],
        at_one[0],
        at_one[1],
        residual_share
    );
    assert!(half[0] < 0.03 && half[1] < 0.005, "{half:?}");
    assert!(most[1] < 0.5 * most[0], "{most:?}");
    assert!(at_one[1] < 1e-6 && at_one[0] > 1e-4, "{at_one:?}");
    // The residual is the static compliance of the dropped modes from the full model.
    let dropped = modes
        .modes
        .iter()
        .filter(|x| x.frequency_hz > cutoff)
        .fold(Matrix3::zeros(), |g, x| {
            g + x.receptance_at(C64::new(0.0, 0.0)).map(|v| v.re)
        });
    assert!((dropped - plain.residual).amax() < 1e-9 * modes.static_compliance.amax());
}

#[test]
fn receptance_is_reciprocal_and_stiffness_symmetric() {
    // Default pose and a second pose, with gravity prestress.
    for pose in [None, Some([0.6, 2.4, 4.9, 0.17, 0.16, 0.165])] {
        let mut p = MachineParameters {
            damping_zeta: 0.02,
            ..Default::default()
        };
        if let Some(q) = pose {
            p.q0 = q;
        }
        let m = MachineModel::new(p).unwrap();
        for condition in [ActuatorCondition::Servo, ActuatorCondition::Locked] {
            let sys = ToolPointSystem::new(&m, condition).unwrap();
            let mut worst = 0.0f64;
            for k in 0..200 {
                let w = TWO_PI * 10f64.powf(1.0 + 2.7 * k as f64 / 199.0);
                let g = sys.receptance(w).unwrap();
                let e = (g - g.transpose()).map(|v| v.norm()).max() / g.map(|v| v.norm()).max();
                worst = worst.max(e);
            }
            println!(
                "pose {pose:?} {condition:?}: raw K asymmetry {:.2e}, C asymmetry {:.2e}, \
                 max |G − Gᵀ|/max|G| {worst:.2e}",
                sys.stiffness_asymmetry, sys.damping_asymmetry
            );
            assert!(
                sys.stiffness_asymmetry < 1e-9,
                "{}",
                sys.stiffness_asymmetry
            );
            assert!(sys.damping_asymmetry < 1e-9, "{}", sys.damping_asymmetry);
            assert!(worst < 1e-12, "{worst}");
        }
    }
}

#[test]
fn modal_stiffness_is_that_of_the_mass_normalised_modes_when_undamped() {
    // Actuators locked, no damping: real modes, so k_j = ω²/(J φ)_j² with φ the
    // mass-normalised modes of the generalized symmetric eigenproblem (modal.rs).
    let m = model(0.0);
    let lin = linearize(&m).unwrap();
    let reference = lin.modes(&m, ActuatorCondition::Locked).unwrap();
    let sys = ToolPointSystem::from_linearization(&m, &lin, ActuatorCondition::Locked).unwrap();
    let modes = sys.modes().unwrap();
    let mut worst = 0.0f64;
    for (ours, theirs) in modes.modes.iter().zip(&reference.modes) {
        assert!(ours.damping_ratio.abs() < 1e-9);
        let rel = (ours.frequency_hz - theirs.frequency_hz).abs() / theirs.frequency_hz;
        assert!(
            rel < 1e-9,
            "{} vs {}",
            ours.frequency_hz,
            theirs.frequency_hz
        );
        let w = TWO_PI * theirs.frequency_hz;
        let phi = &lin.tool_jacobian * &theirs.shape;
        for j in 0..3 {
            let tool = phi[j];
            // Only directions in which the mode is seen above round-off.
            if tool.abs() < 1e-6 * phi.amax().max(1e-300) || phi.amax() < 1e-9 {
                continue;
            }
            let k = w * w / (tool * tool);
            let e = (ours.modal_stiffness[j].unwrap() - k).abs() / k;
            worst = worst.max(e);
            assert!(
                e < 1e-7,
                "mode {} dir {j}: {:?} vs {k}",
                theirs.frequency_hz,
                ours.modal_stiffness
            );
        }
    }
    println!("undamped locked modes: modal stiffness vs ω²/(Jφ)² worst {worst:.2e}");
}
