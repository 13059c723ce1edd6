//! Finite-element reference for one link: Euler–Bernoulli (Hermite cubic) beam elements
//! with consistent mass, the base condition of the bending direction, and the tip mass
//! M and tip inertia J lumped on the last node. Its frequencies converge to the exact
//! tip-mass values, an independent check of the shape functions (MODEL.md Sec. 4).

use super::rayleigh_ritz::TipLoad;
use super::section::LinkProperties;
use super::shape::EndCondition;
use crate::error::{Error, Result};
use crate::numerics::eigen::generalized_symmetric;
use nalgebra::DMatrix;

/// Default mesh of the reference.
pub const DEFAULT_ELEMENTS: usize = 50;

/// Stiffness and consistent mass of one Hermite-cubic Euler–Bernoulli element of
/// length `h`, bending stiffness `ei` and mass per length `rho_a`, in the DOF order
/// (w_a, w_a', w_b, w_b') (rotary inertia neglected).
pub fn hermite_element(h: f64, ei: f64, rho_a: f64) -> ([[f64; 4]; 4], [[f64; 4]; 4]) {
    #[rustfmt::skip]
    let ke = [
        [12.0, 6.0 * h, -12.0, 6.0 * h],
        [6.0 * h, 4.0 * h * h, -6.0 * h, 2.0 * h * h],
        [-12.0, -6.0 * h, 12.0, -6.0 * h],
        [6.0 * h, 2.0 * h * h, -6.0 * h, 4.0 * h * h],
    ];
    #[rustfmt::skip]
    let me = [
        [156.0, 22.0 * h, 54.0, -13.0 * h],
        [22.0 * h, 4.0 * h * h, 13.0 * h, -3.0 * h * h],
        [54.0, 13.0 * h, 156.0, -22.0 * h],
        [-13.0 * h, -3.0 * h * h, -22.0 * h, 4.0 * h * h],
    ];
    let ks = ei / h.powi(3);
    let ms = rho_a * h / 420.0;
    (ke.map(|r| r.map(|v| ks * v)), me.map(|r| r.map(|v| ms * v)))
}

/// Global stiffness and mass of the free–free beam with `elements` elements
/// (DOFs: w_0, w_0', w_1, w_1', ...), tip load on the last node.
pub fn beam_matrices(
    link: &LinkProperties,
    tip: TipLoad,
    elements: usize,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = 2 * (elements + 1);
    let h = link.length / elements as f64;
    let (ke, me) = hermite_element(h, link.bending_stiffness(), link.mass_per_length());
    let mut k = DMatrix::zeros(n, n);
    let mut m = DMatrix::zeros(n, n);
    for e in 0..elements {
        for a in 0..4 {
            for b in 0..4 {
                k[(2 * e + a, 2 * e + b)] += ke[a][b];
                m[(2 * e + a, 2 * e + b)] += me[a][b];
            }
        }
    }
    m[(n - 2, n - 2)] += tip.mass;
    m[(n - 1, n - 1)] += tip.inertia;
    (k, m)
}

/// The first `count` natural frequencies (Hz) of one link with the given base condition
/// (pinned or fixed) and tip load, from `elements` beam elements.
pub fn frequencies_hz(
    link: &LinkProperties,
    base: EndCondition,
    tip: TipLoad,
    elements: usize,
    count: usize,
) -> Result<Vec<f64>> {
    link.validate()?;
    tip.validate()?;
    if elements == 0 {
        return Err(Error::parameter("elements", elements, "must be at least 1"));
    }
    let (k, m) = beam_matrices(link, tip, elements);
    let n = k.nrows();
    let removed: &[usize] = match base {
        EndCondition::Pinned => &[0],
        EndCondition::Fixed => &[0, 1],
        other => {
            return Err(Error::parameter(
                "base condition",
                format!("{other:?}"),
                "the finite-element reference supports pinned or fixed bases",
            ));
        }
    };
    let keep: Vec<usize> = (0..n).filter(|i| !removed.contains(i)).collect();
    let kr = DMatrix::from_fn(keep.len(), keep.len(), |a, b| k[(keep[a], keep[b])]);
    let mr = DMatrix::from_fn(keep.len(), keep.len(), |a, b| m[(keep[a], keep[b])]);
    let eig = generalized_symmetric(&kr, &mr)?;
    // A pinned base always has the rigid rotation about the pin (λ = 0): skip it.
    let two_pi = 2.0 * std::f64::consts::PI;
    let rigid = usize::from(base == EndCondition::Pinned);
    if rigid == 1 && eig.values.len() > 1 && eig.values[0].abs() > 1e-6 * eig.values[1].abs() {
        return Err(Error::Numerical(format!(
            "pinned link: expected a rigid mode, lowest eigenvalue is {}",
            eig.values[0]
        )));
    }
    let freqs: Vec<f64> = eig
        .values
        .iter()
        .skip(rigid)
        .map(|v| v.max(0.0).sqrt() / two_pi)
        .take(count)
        .collect();
    if freqs.len() < count {
        return Err(Error::parameter(
            "elements",
            elements,
            format!("too few to resolve {count} modes"),
        ));
    }
    Ok(freqs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::shape::{Family, TESTED_MASS_RATIOS, TipRatios, eigenvalues};

    #[test]
    fn fifty_elements_match_the_mass_family_to_four_digits() {
        let link = LinkProperties::TABLE1;
        for r in TESTED_MASS_RATIOS.into_iter().chain([1e3]) {
            for j in [0.0, 0.01, 0.1, 1.0] {
                let ratios = TipRatios {
                    mass_ratio: r,
                    inertia_ratio: j,
                };
                let tip = TipLoad::from_ratios(&link, ratios);
                for (fam, base) in [
                    (Family::FixedMass, EndCondition::Fixed),
                    (Family::PinnedMass, EndCondition::Pinned),
                ] {
                    let fe = frequencies_hz(&link, base, tip, 50, 6).unwrap();
                    let lam = eigenvalues(fam, ratios, 6).unwrap();
                    for (k, (f, l)) in fe.iter().zip(&lam).enumerate() {
                        let exact = link.hz_from_lambda(*l);
                        let rel = (f - exact) / exact;
                        assert!(rel.abs() < 5e-5, "{fam} r={r} j={j} mode {}: {rel}", k + 1);
                        // Conforming elements with consistent mass bound from above (up to
                        // the eigen solver's round-off, ~1e-9 of the lowest mode).
                        assert!(
                            rel > -1e-7,
                            "{fam} r={r} j={j} mode {}: below exact by {rel}",
                            k + 1
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn error_falls_with_mesh_refinement_at_fourth_order() {
        let link = LinkProperties::TABLE1;
        let ratios = TipRatios::mass_only(2.0 / 3.0);
        let tip = TipLoad::from_ratios(&link, ratios);
        let exact: Vec<f64> = eigenvalues(Family::FixedMass, ratios, 3)
            .unwrap()
            .iter()
            .map(|l| link.hz_from_lambda(*l))
            .collect();
        let mut prev = f64::INFINITY;
        for n in [4, 8, 16, 32] {
            let fe = frequencies_hz(&link, EndCondition::Fixed, tip, n, 3).unwrap();
            let err = ((fe[2] - exact[2]) / exact[2]).abs();
            if prev.is_finite() {
                // Hermite elements: frequency error ∝ h⁴ → ratio ≈ 16 per halving.
                assert!(prev / err > 12.0, "n={n}: {prev} -> {err}");
            }
            prev = err;
        }
    }

    #[test]
    fn bad_input_is_refused() {
        let link = LinkProperties::TABLE1;
        let tip = TipLoad {
            mass: -1.0,
            inertia: 0.0,
        };
        assert!(frequencies_hz(&link, EndCondition::Fixed, tip, 10, 2).is_err());
        let tip = TipLoad {
            mass: 0.0,
            inertia: 0.0,
        };
        assert!(frequencies_hz(&link, EndCondition::Free, tip, 10, 2).is_err());
        assert!(frequencies_hz(&link, EndCondition::Fixed, tip, 0, 2).is_err());
    }
}
