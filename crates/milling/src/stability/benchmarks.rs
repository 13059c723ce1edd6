//! The published benchmark of Insperger & Stépán (2004) and Ding et al. (2010): a
//! structure flexible in x only, f_n = 922 Hz, ζ = 0.011, m = 0.03993 kg
//! (k = m ω_n² = 1.340 MN/m), N = 2, K_t = 6e8 N/m², K_n = 2e8 N/m² (their normal
//! coefficient is our radial K_rc: F_n = K_n a h acts along −r, as F_r here),
//! down-milling, 5,000-25,000 rpm, 0-10 mm; and the same with an equal mode in y.
//!
//! Printed tables (for the report): `cargo test -p milling --release -- --ignored
//! --nocapture convergence_table` and `... timing_fifteen_modes`.

use super::lobes::{critical_depth, zoa_curve};
use super::*;
use std::f64::consts::PI;
use std::time::Instant;

/// The published 1-DOF benchmark's mode (Insperger & Stépán 2004): 922 Hz, ζ = 0.011,
/// m = 0.03993 kg.
pub(super) fn mode() -> ModalParameters {
    let w = 2.0 * PI * 922.0;
    ModalParameters::new(922.0, 0.011, 0.03993 * w * w)
}

/// The benchmark structure, flexible in x only.
pub(super) fn one_dof() -> ToolPointStructure {
    ToolPointStructure::from_modes(&[mode()], &[], &[]).unwrap()
}

fn two_dof() -> ToolPointStructure {
    ToolPointStructure::from_modes(&[mode()], &[mode()], &[]).unwrap()
}

/// The benchmark cut: N = 2, K_t = 6e8, K_n = 2e8 N/m², down-milling at a_e/D = `ae`.
pub(super) fn cut(ae: f64) -> Cut {
    Cut {
        teeth: 2,
        radial_immersion: ae,
        mode: MillingMode::Down,
        k_tc: 6e8,
        k_rc: 2e8,
        k_ac: 0.0,
        ..Cut::default()
    }
}

fn opts(method: DiscretizationMethod, steps: usize) -> LobesOptions {
    LobesOptions {
        method,
        steps,
        ..LobesOptions::default()
    }
}

/// a_lim (m) at one speed.
fn a_lim(s: &ToolPointStructure, c: &Cut, rpm: f64, o: &LobesOptions) -> f64 {
    let mut model = FloquetModel::new(s, c, o.method, o.steps).unwrap();
    model.set_speed(rpm).unwrap();
    critical_depth(&mut model, o).a_lim_m.unwrap_or(f64::NAN)
}

/// The growth factor per tooth period of a direct simulation of the delay equation
/// (independent of the discretisations): classical RK4 with `sub` steps per period,
/// H(t) evaluated at the stage times, the delayed output linearly interpolated in the
/// stored history; (‖·‖ over the last `window` periods)^(1/window) after `periods`.
fn time_domain_growth(s: &ToolPointStructure, c: &Cut, rpm: f64, depth: f64) -> f64 {
    let (sub, periods, window) = (400, 300, 100);
    let f = directional::SpecificForce::new(c);
    let tau = c.tooth_period_s(rpm);
    let h = tau / sub as f64;
    let omega = 2.0 * PI * rpm / 60.0;
    let n = s.states();
    let cxy = s.c.rows(0, 2).into_owned();
    let mut x = nalgebra::DVector::from_fn(n, |i, _| if i == 0 { 1e-6 } else { 0.0 });
    let mut hist: Vec<nalgebra::Vector2<f64>> = vec![nalgebra::Vector2::zeros(); sub + 1];
    let rhs = |t: f64, x: &nalgebra::DVector<f64>, yd: nalgebra::Vector2<f64>| {
        let hm = f.at(omega * t, depth);
        let y = &cxy * x;
        let dy = nalgebra::Vector2::new(y[0] - yd[0], y[1] - yd[1]);
        let force = hm * dy;
        &s.a * x + &s.b * nalgebra::DVector::from_column_slice(force.as_slice())
    };
    let mut norms = Vec::new();
    let mut t = 0.0;
    for _ in 0..periods {
        let mut peak: f64 = 0.0;
        for j in 0..sub {
            // hist[j] = y(t − τ), hist[j + 1] = y(t − τ + h)
            let (y0, y1) = (hist[j], hist[j + 1]);
            let ym = (y0 + y1) * 0.5;
            let k1 = rhs(t, &x, y0);
            let k2 = rhs(t + h / 2.0, &(&x + &k1 * (h / 2.0)), ym);
            let k3 = rhs(t + h / 2.0, &(&x + &k2 * (h / 2.0)), ym);
            let k4 = rhs(t + h, &(&x + &k3 * h), y1);
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            t += h;
            peak = peak.max(x.norm());
            let y = &cxy * &x;
            hist[j] = nalgebra::Vector2::new(y[0], y[1]);
        }
        // hist[j] now holds y(t_period_start + (j+1) h); shift so hist[j] = y(t − τ + j h).
        hist.rotate_right(1);
        hist[0] = hist[sub];
        norms.push(peak);
    }
    (norms[periods - 1] / norms[periods - 1 - window]).powf(1.0 / window as f64)
}

/// The discretisation converges as m grows: the change of a_lim from m to 2m falls,
/// for the semi-discretisation with observed order ≥ 1.2 everywhere (2 where the entry
/// and exit angles are nodes); semi- and full discretisation agree at m = 160 to 0.5 %
/// in slotting and half immersion and to 5 % at a_e/D = 0.05 (the full discretisation
/// samples H at the nodes and jitters by O(h) when the entry angle falls between them).
#[test]
fn one_dof_convergence_and_agreement() {
    let s = one_dof();
    for (ae, rpm, order_sd, gap_max) in [
        (1.0, 10_000.0, 1.8, 0.005),
        (0.5, 20_000.0, 1.8, 0.005),
        (0.05, 18_000.0, 1.2, 0.05),
        (0.05, 22_000.0, 1.2, 0.05),
    ] {
        let c = cut(ae);
        let sd: Vec<f64> = [20, 40, 80, 160]
            .iter()
            .map(|&m| {
                let o = LobesOptions {
                    rel_tol: 1e-7,
                    ..opts(DiscretizationMethod::Semi, m)
                };
                a_lim(&s, &c, rpm, &o)
            })
            .collect();
        let (d1, d2) = ((sd[1] - sd[2]).abs(), (sd[2] - sd[3]).abs());
        let order = (d1 / d2).log2();
        assert!(
            order > order_sd,
            "sd a_e/D {ae} {rpm}: {sd:?} order {order}"
        );
        let o = LobesOptions {
            rel_tol: 1e-7,
            ..opts(DiscretizationMethod::Full, 160)
        };
        let fd = a_lim(&s, &c, rpm, &o);
        let gap = (sd[3] - fd).abs() / sd[3];
        assert!(gap < gap_max, "a_e/D {ae} {rpm}: sd {} fd {fd}", sd[3]);
    }
}

/// An independent check by direct simulation of the delay equation: at 0.96 a_lim the
/// vibration decays, at 1.04 a_lim it grows, and the boundary interpolated between them
/// is within 1.5 % of a_lim (from the semi-discretisation, m = 80; measured 0.2-0.6 %),
/// for Hopf and flip points, straight and helical flutes (β = 30°, D = 10 mm: the flute
/// lag over the depth is 0.1-0.3 rad).
#[test]
fn one_dof_boundary_against_time_domain_simulation() {
    let s = one_dof();
    for (ae, rpm, helix) in [
        (1.0, 10_000.0, 0.0),
        (0.5, 20_000.0, 0.0),
        (0.05, 18_000.0, 0.0),
        (0.5, 20_000.0, 30.0),
        (0.05, 18_000.0, 30.0),
    ] {
        let c = Cut {
            helix_deg: helix,
            diameter_m: 0.01,
            ..cut(ae)
        };
        let a = a_lim(&s, &c, rpm, &opts(DiscretizationMethod::Semi, 80));
        let below = time_domain_growth(&s, &c, rpm, 0.96 * a);
        let above = time_domain_growth(&s, &c, rpm, 1.04 * a);
        // The simulated boundary, by linear interpolation of the growth in the depth.
        let ratio = 0.96 + 0.08 * (1.0 - below) / (above - below);
        println!(
            "a_e/D {ae} {rpm} helix {helix}: a_lim {a:.6e}, growth {below:.5} {above:.5}, \
             simulated boundary / a_lim = {ratio:.4}"
        );
        assert!(
            below < 1.0 && above > 1.0 && (ratio - 1.0).abs() < 0.015,
            "a_e/D {ae} {rpm} rpm helix {helix}, a_lim {a}: {below} {above}"
        );
    }
}

/// Features of the published diagrams (Insperger & Stépán 2004 Fig. 5, Ding et al. 2010
/// Fig. 3): at a_e/D = 0.05 flip (period-doubling) lobes appear between the Hopf lobes,
/// with chatter at odd multiples of half the tooth-passing frequency; at a_e/D = 1 the
/// minimum of the lobes is near the zero-order value 8kζ(1+ζ)/(N K_rc) = 0.298 mm; the
/// lobe peaks lie within 8 % of n = 60 f_n/(N k).
#[test]
fn one_dof_published_features() {
    let s = one_dof();
    let rpm = rpm_grid(5000.0, 25000.0, 201).unwrap();
    let low = stability_diagram(&s, &cut(0.05), &rpm, &LobesOptions::default()).unwrap();
    let flips: Vec<usize> = (0..rpm.len())
        .filter(|&i| low.discretization.kind[i] == ChatterKind::Flip)
        .collect();
    assert!(flips.len() > 20, "{} flip speeds", flips.len());
    for &i in &flips {
        let ft = 2.0 * rpm[i] / 60.0;
        let q = low.discretization.chatter_hz[i].unwrap() / (ft / 2.0);
        assert!(
            (q - q.round()).abs() < 1e-6 && q.round() as i64 % 2 == 1,
            "{q}"
        );
    }
    // The flip lobes lie where the zero-order approximation (which cannot see them)
    // predicts much larger depths.
    let i18 = rpm.iter().position(|&n| n == 18_000.0).unwrap();
    assert_eq!(low.discretization.kind[i18], ChatterKind::Flip);
    assert!(low.discretization.a_lim_m[i18].unwrap() < 0.5 * low.zoa.a_lim_m[i18].unwrap());
    let slot = stability_diagram(&s, &cut(1.0), &rpm, &LobesOptions::default()).unwrap();
    let amin = slot
        .discretization
        .a_lim_m
        .iter()
        .flatten()
        .fold(f64::INFINITY, |a, &b| a.min(b));
    let zmin = 8.0 * mode().stiffness_n_per_m * 0.011 * 1.011 / (2.0 * 2e8);
    assert!((amin - zmin).abs() < 0.15 * zmin, "min {amin} vs {zmin}");
    // Peaks: local maxima of the Hopf lobes above 1 mm.
    let a: Vec<f64> = slot
        .discretization
        .a_lim_m
        .iter()
        .map(|v| v.unwrap_or(f64::NAN))
        .collect();
    for k in [2.0, 3.0] {
        let nk = 60.0 * 922.0 / (2.0 * k);
        let window: Vec<usize> = (0..rpm.len())
            .filter(|&i| (rpm[i] - nk).abs() < 0.15 * nk)
            .collect();
        let peak = *window
            .iter()
            .max_by(|&&i, &&j| a[i].partial_cmp(&a[j]).unwrap())
            .unwrap();
        assert!(
            (rpm[peak] - nk).abs() < 0.08 * nk,
            "k = {k}: peak at {} vs {nk}",
            rpm[peak]
        );
    }
}

/// Two equal modes (x and y), slotting: the zero-order approximation agrees with the
/// discretisation at the minimum of the lobes (within 1 %) and at the lobe peaks
/// (within 15 %); at a_e/D = 0.05 it does not (the strongly intermittent cut: H(t) is
/// far from its average), which the test records.
#[test]
fn two_dof_zoa_against_discretisation() {
    let s = two_dof();
    let rpm = rpm_grid(5000.0, 25000.0, 201).unwrap();
    let d = stability_diagram(&s, &cut(1.0), &rpm, &LobesOptions::default()).unwrap();
    let z: Vec<f64> = d
        .zoa
        .a_lim_m
        .iter()
        .map(|v| v.unwrap_or(f64::NAN))
        .collect();
    let a: Vec<f64> = d
        .discretization
        .a_lim_m
        .iter()
        .map(|v| v.unwrap_or(f64::NAN))
        .collect();
    let zmin = z.iter().cloned().fold(f64::INFINITY, f64::min);
    let amin = a.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(
        (zmin - amin).abs() < 0.01 * amin,
        "min zoa {zmin} sd {amin}"
    );
    for k in [2.0, 3.0] {
        let nk = 60.0 * 922.0 / (2.0 * k);
        let window: Vec<usize> = (0..rpm.len())
            .filter(|&i| (rpm[i] - nk).abs() < 0.15 * nk)
            .collect();
        let pz = window.iter().map(|&i| z[i]).fold(0.0, f64::max);
        let pa = window.iter().map(|&i| a[i]).fold(0.0, f64::max);
        assert!(
            (pz - pa).abs() < 0.15 * pa,
            "peak k = {k}: zoa {pz} sd {pa}"
        );
    }
    assert!(
        d.discretization
            .kind
            .iter()
            .all(|k| *k == ChatterKind::Hopf)
    );
    let low = stability_diagram(&s, &cut(0.05), &rpm, &LobesOptions::default()).unwrap();
    let worst = (0..rpm.len())
        .filter_map(|i| {
            Some(
                (low.zoa.a_lim_m[i]? - low.discretization.a_lim_m[i]?).abs()
                    / low.discretization.a_lim_m[i]?,
            )
        })
        .fold(0.0, f64::max);
    assert!(worst > 0.3, "{worst}");
}

/// The table of the report: a_lim at a few speeds for m = 10 … 320 by both methods,
/// with the observed order log2(|a_m − a_2m| / |a_2m − a_4m|).
#[test]
#[ignore]
fn convergence_table() {
    let s = one_dof();
    let ms = [10, 20, 40, 80, 160, 320];
    println!("1-DOF benchmark, a_lim (mm); order from m = 40, 80, 160");
    for (ae, rpm) in [
        (1.0, 5_000.0),
        (1.0, 10_000.0),
        (1.0, 16_000.0),
        (0.5, 20_000.0),
        (0.1, 18_000.0),
        (0.05, 18_000.0),
        (0.05, 22_000.0),
    ] {
        for method in [DiscretizationMethod::Semi, DiscretizationMethod::Full] {
            let v: Vec<f64> = ms
                .iter()
                .map(|&m| {
                    a_lim(
                        &s,
                        &cut(ae),
                        rpm,
                        &LobesOptions {
                            rel_tol: 1e-8,
                            ..opts(method, m)
                        },
                    )
                })
                .collect();
            let order = ((v[2] - v[3]).abs() / (v[3] - v[4]).abs()).log2();
            let cells: Vec<String> = v.iter().map(|a| format!("{:.5}", a * 1e3)).collect();
            println!(
                "a_e/D {ae:4} {rpm:6.0} rpm {}: {} | order {order:.2}",
                method.name(),
                cells.join(" "),
            );
        }
    }
    let s2 = two_dof();
    let rpm = rpm_grid(5000.0, 25000.0, 401).unwrap();
    for ae in [1.0, 0.5, 0.1, 0.05] {
        let d = stability_diagram(&s2, &cut(ae), &rpm, &LobesOptions::default()).unwrap();
        let z = zoa_curve(&s2, &cut(ae), &rpm, 0.01).unwrap();
        let mins = |c: &LobeCurve| {
            c.a_lim_m
                .iter()
                .flatten()
                .fold(f64::INFINITY, |a, &b| a.min(b))
        };
        let mut worst: f64 = 0.0;
        let mut mean = 0.0;
        let mut cnt = 0.0;
        for i in 0..rpm.len() {
            if let (Some(a), Some(b)) = (z.a_lim_m[i], d.discretization.a_lim_m[i]) {
                let e = (a - b).abs() / b;
                worst = worst.max(e);
                mean += e;
                cnt += 1.0;
            }
        }
        println!(
            "2-DOF a_e/D {ae}: min a_lim zoa {:.4} mm, sd {:.4} mm; |zoa − sd|/sd mean {:.3}, max {:.3}",
            mins(&z) * 1e3,
            mins(&d.discretization) * 1e3,
            mean / cnt,
            worst
        );
    }
}

/// A machine-like structure: 15 modes (n = 30) below 5 kHz, x/y coupled by a rotation
/// of the modal directions, z coupled to x.
pub(crate) fn fifteen_modes() -> ToolPointStructure {
    let m = |f: f64, z: f64, k: f64| ModalParameters::new(f, z, k);
    let x = [
        m(610.0, 0.03, 2.0e7),
        m(922.0, 0.011, 1.34e6),
        m(1500.0, 0.02, 8e6),
        m(2300.0, 0.025, 1.5e7),
        m(3100.0, 0.02, 3e7),
        m(4400.0, 0.03, 5e7),
    ];
    let y = [
        m(700.0, 0.03, 2.5e7),
        m(1010.0, 0.015, 1.6e6),
        m(1700.0, 0.02, 9e6),
        m(2600.0, 0.025, 2e7),
        m(3500.0, 0.02, 3.5e7),
        m(4800.0, 0.03, 6e7),
    ];
    let z = [
        m(1200.0, 0.02, 5e7),
        m(2900.0, 0.03, 8e7),
        m(4100.0, 0.03, 1e8),
    ];
    let s = ToolPointStructure::from_modes(&x, &y, &z).unwrap();
    let (c, sn) = (0.3f64.cos(), 0.3f64.sin());
    let r = nalgebra::DMatrix::from_row_slice(3, 3, &[c, -sn, 0.1, sn, c, 0.0, 0.0, 0.0, 1.0]);
    ToolPointStructure::new(s.a.clone(), &s.b * r.transpose(), &r * &s.c).unwrap()
}

/// The cut of the [`fifteen_modes`] benchmarks: half immersion, K_t = 600, K_r = 200,
/// K_a = 100 N/mm².
fn fifteen_modes_cut() -> Cut {
    Cut {
        k_tc: 6e8,
        k_rc: 2e8,
        k_ac: 1e8,
        radial_immersion: 0.5,
        ..Cut::default()
    }
}

/// Mean wall time (s) of `calls` calls of `f`.
fn seconds_per_call(calls: u32, mut f: impl FnMut()) -> f64 {
    let t = Instant::now();
    for _ in 0..calls {
        f();
    }
    t.elapsed().as_secs_f64() / calls as f64
}

/// Cost of a 400-speed diagram of [`fifteen_modes`] (n = 30, m = 40, N = 110), both
/// methods, with the work counts; prints a few points.
#[test]
#[ignore]
fn timing_fifteen_modes() {
    let s = fifteen_modes();
    let rpm = rpm_grid(5000.0, 25000.0, 400).unwrap();
    let c = fifteen_modes_cut();
    for method in [DiscretizationMethod::Full, DiscretizationMethod::Semi] {
        let opts = LobesOptions {
            method,
            ..LobesOptions::default()
        };
        let t = Instant::now();
        let z = lobes::zoa_curve(&s, &c, &rpm, opts.depth_max_m).unwrap();
        let tz = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let mut model = FloquetModel::new(&s, &c, method, opts.steps).unwrap();
        let mut evals = 0;
        let mut out = Vec::new();
        for &n in &rpm {
            model.set_speed(n).unwrap();
            let d = lobes::critical_depth(&mut model, &opts);
            evals += d.evaluations;
            out.push(d);
        }
        let td = t.elapsed().as_secs_f64();
        println!(
            "{method:?}: N = {}, zoa {tz:.3} s, discretisation {td:.3} s, {evals} evaluations ({:.2} ms each), {:?}",
            model.dimension(),
            td / evals as f64 * 1e3,
            model.work()
        );
        for i in (0..rpm.len()).step_by(40) {
            println!(
                "  {:7.0} zoa {:?} disc {:?} {:?} {:?}",
                rpm[i],
                z.a_lim_m[i].map(|a| a * 1e3),
                out[i].a_lim_m.map(|a| a * 1e3),
                out[i].chatter_hz,
                out[i].kind
            );
        }
    }
}

/// Cost of one monodromy, one spectral-radius evaluation, all eigenvalues and the
/// critical multiplier for [`fifteen_modes`] at 11,015 rpm; ρ(a) there.
#[test]
#[ignore]
fn timing_parts() {
    let s = fifteen_modes();
    let c = fifteen_modes_cut();
    for method in [DiscretizationMethod::Full, DiscretizationMethod::Semi] {
        let mut model = FloquetModel::new(&s, &c, method, 40).unwrap();
        model.set_speed(11015.0).unwrap();
        let tb = seconds_per_call(100, || {
            model.monodromy(5e-4);
        });
        let tf = seconds_per_call(100, || {
            model.log_spectral_radius(5e-4, f64::NEG_INFINITY);
        });
        let te = seconds_per_call(20, || {
            model.spectral_radius(5e-4);
        });
        let tc = seconds_per_call(20, || {
            model.critical_multiplier(5e-4);
        });
        println!(
            "{method:?}: build {:.3} ms, build+16 squarings {:.3} ms, build+eig {:.3} ms, critical {:.3} ms",
            tb * 1e3,
            tf * 1e3,
            te * 1e3,
            tc * 1e3
        );
        for a in [1e-4, 3e-4, 5e-4, 5.5e-4, 6e-4, 7e-4, 8e-4, 8.5e-4, 1e-3] {
            println!("   a = {a:.1e}: rho = {:.6}", model.spectral_radius(a));
        }
    }
}

/// Convergence in m of a_lim for [`fifteen_modes`] at three speeds (modes to 4.8 kHz:
/// the full discretisation needs m ≥ 160 to see the flip lobe at 11,015 rpm).
#[test]
#[ignore]
fn convergence_fifteen() {
    let s = fifteen_modes();
    let c = fifteen_modes_cut();
    for rpm in [5000.0, 11015.0, 23045.0] {
        for method in [DiscretizationMethod::Full, DiscretizationMethod::Semi] {
            let mut line = format!("{rpm} {method:?}:");
            for m in [20, 40, 80, 160, 320] {
                let opts = LobesOptions {
                    method,
                    steps: m,
                    rel_tol: 1e-6,
                    depth_grid: 40,
                    ..LobesOptions::default()
                };
                let mut model = FloquetModel::new(&s, &c, method, m).unwrap();
                model.set_speed(rpm).unwrap();
                let d = lobes::critical_depth(&mut model, &opts);
                line += &format!(
                    " m={m}: {:.5} {:?} {:.1};",
                    d.a_lim_m.unwrap_or(f64::NAN) * 1e3,
                    d.kind,
                    d.chatter_hz.unwrap_or(0.0)
                );
            }
            println!("{line}");
        }
    }
}

/// Frame check: rotating the structure about z by θ (B → B Rᵀ, C → R C) and the feed
/// direction by the same θ leaves the lobes unchanged (ZOA and semi-discretisation, a
/// coupled 2-DOF structure in half immersion, up-milling, helix 30°).
#[test]
fn lobes_are_invariant_under_a_rotation_of_structure_and_feed() {
    let s = ToolPointStructure::from_modes(
        &[ModalParameters::new(922.0, 0.011, 1.34e6)],
        &[ModalParameters::new(1200.0, 0.02, 3e6)],
        &[ModalParameters::new(1500.0, 0.03, 5e6)],
    )
    .unwrap();
    let th: f64 = 0.7;
    let (c, sn) = (th.cos(), th.sin());
    let r = nalgebra::DMatrix::from_row_slice(3, 3, &[c, -sn, 0.0, sn, c, 0.0, 0.0, 0.0, 1.0]);
    let rotated = ToolPointStructure::new(s.a.clone(), &s.b * r.transpose(), &r * &s.c).unwrap();
    let base = Cut {
        radial_immersion: 0.5,
        mode: MillingMode::Up,
        helix_deg: 30.0,
        diameter_m: 0.01,
        k_ac: 1e8,
        ..cut(0.5)
    };
    let turned = Cut {
        feed_angle_deg: th.to_degrees(),
        ..base
    };
    let rpm = [7000.0, 12000.0, 19000.0];
    let o = LobesOptions {
        rel_tol: 1e-6,
        ..LobesOptions::default()
    };
    let d0 = stability_diagram(&s, &base, &rpm, &o).unwrap();
    let d1 = stability_diagram(&rotated, &turned, &rpm, &o).unwrap();
    for (i, n) in rpm.iter().enumerate() {
        for (a, b) in [
            (d0.zoa.a_lim_m[i], d1.zoa.a_lim_m[i]),
            (d0.discretization.a_lim_m[i], d1.discretization.a_lim_m[i]),
        ] {
            let (a, b) = (a.unwrap(), b.unwrap());
            assert!((a - b).abs() < 1e-5 * a, "{n} rpm: {a} vs {b}");
        }
    }
    // ... and a different feed angle alone does change them.
    let d2 = stability_diagram(&s, &turned, &rpm, &o).unwrap();
    let diff =
        (d2.discretization.a_lim_m[1].unwrap() - d0.discretization.a_lim_m[1].unwrap()).abs();
    assert!(diff > 1e-3 * d0.discretization.a_lim_m[1].unwrap());
}
