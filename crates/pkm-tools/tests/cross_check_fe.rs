//! Issue 5, item 3: the assumed-mode frequencies of the whole machine (actuators locked)
//! converge from above to the axially rigid finite-element reference as p grows.

use pkm_core::dynamics::{MachineParameters, ShapeChoice};
use pkm_core::link::Family;

use pkm_tools::study::cross_check::{CrossCheck, cross_check};

/// The Rayleigh–Ritz bound holds to the FE reference's own accuracy (Richardson
/// extrapolation, ~1e-7), the gap never grows with p, and closes below `final_gap`.
fn assert_converges(c: &CrossCheck, label: &str, final_gap: f64) {
    for p in 1..=6 {
        for k in 0..c.assumed[p - 1].len().min(18) {
            let g = c.gap(p, k);
            assert!(
                g > -1e-7,
                "{label} p={p} mode {}: below the FE reference by {g:e}",
                k + 1
            );
            if p > 1 && k < c.assumed[p - 2].len() {
                assert!(
                    g <= c.gap(p - 1, k) + 1e-8,
                    "{label} p={p} mode {}: gap grew",
                    k + 1
                );
            }
        }
    }
    let worst = (0..18).map(|k| c.gap(6, k)).fold(0.0, f64::max);
    eprintln!(
        "{label}: largest gap at p = 6 over 18 modes {worst:.2e}\n{}",
        c.table(18)
    );
    assert!(worst < final_gap, "{label}: {worst:e}");
}

#[test]
fn recommended_sets_converge_to_the_fe_reference() {
    let c = cross_check(&MachineParameters::default()).unwrap();
    assert_converges(&c, "recommended", 3e-5);
}

#[test]
fn classical_families_converge_too_at_a_heavy_platform() {
    let mut p = MachineParameters::default();
    p.set_mass_ratio(50.0);
    p.out_of_plane = ShapeChoice::Family(Family::FixedFree);
    p.in_plane = ShapeChoice::Family(Family::PinnedFree);
    let c = cross_check(&p).unwrap();
    // Free-tip shapes miss the tip load: they converge more slowly.
    assert_converges(&c, "fixed-free / pinned-free at r = 50", 1e-2);
}
