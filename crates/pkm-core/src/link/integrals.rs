//! Shape integrals of a set (precomputed once per set): ∫φ, ∫xφ, ∫φ_mφ_n, ∫φ_m''φ_n'',
//! tip values φ(L), φ'(L), and the Gram matrix of any list of shapes with 1 and x
//! (the constant link-inertia integrals of MODEL.md Sec. 5).

use super::shape::ShapeFunction;
use crate::numerics::quadrature::GaussLegendre;
use nalgebra::{DMatrix, DVector};

/// Gauss–Legendre points on [0, L]; doubling them changes no integral beyond 1e-13
/// relative for the shapes used here (λ ≤ 27), see the tests.
pub const INTEGRAL_POINTS: usize = 96;

/// Shape samples at the Gauss–Legendre nodes of [0, L].
struct Samples {
    x: Vec<f64>,
    w: Vec<f64>,
    /// eval[s][i] = [φ, φ', φ'', φ'''] of shape s at node i.
    eval: Vec<Vec<[f64; 4]>>,
}

fn sample(shapes: &[ShapeFunction], length: f64, points: usize) -> Samples {
    let (x, w) = GaussLegendre::new(points).on_interval(0.0, length);
    let eval = shapes
        .iter()
        .map(|s| x.iter().map(|&xi| s.eval(xi)).collect())
        .collect();
    Samples { x, w, eval }
}

/// The integrals of one shape set φ_1..φ_p on a link of length L.
#[derive(Debug, Clone)]
pub struct ShapeIntegrals {
    /// ∫₀ᴸ φ_m dx.
    pub integral: DVector<f64>,
    /// ∫₀ᴸ x φ_m dx.
    pub first_moment: DVector<f64>,
    /// ∫₀ᴸ φ_m φ_n dx.
    pub mass: DMatrix<f64>,
    /// ∫₀ᴸ φ_m'' φ_n'' dx.
    pub curvature: DMatrix<f64>,
    /// φ_m(L).
    pub tip_value: DVector<f64>,
    /// φ_m'(L).
    pub tip_slope: DVector<f64>,
}

impl ShapeIntegrals {
    /// Integrals of `shapes` on [0, `length`].
    pub fn new(shapes: &[ShapeFunction], length: f64) -> Self {
        Self::with_points(shapes, length, INTEGRAL_POINTS)
    }

    /// The same with a chosen number of quadrature points (for convergence checks).
    pub fn with_points(shapes: &[ShapeFunction], length: f64, points: usize) -> Self {
        let p = shapes.len();
        let s = sample(shapes, length, points);
        let quad =
            |f: &dyn Fn(usize) -> f64| -> f64 { (0..s.x.len()).map(|i| s.w[i] * f(i)).sum() };
        let integral = DVector::from_fn(p, |m, _| quad(&|i| s.eval[m][i][0]));
        let first_moment = DVector::from_fn(p, |m, _| quad(&|i| s.x[i] * s.eval[m][i][0]));
        let mass = DMatrix::from_fn(p, p, |m, n| quad(&|i| s.eval[m][i][0] * s.eval[n][i][0]));
        let curvature = DMatrix::from_fn(p, p, |m, n| quad(&|i| s.eval[m][i][2] * s.eval[n][i][2]));
        let tips: Vec<[f64; 4]> = shapes.iter().map(|sh| sh.eval(length)).collect();
        ShapeIntegrals {
            integral,
            first_moment,
            mass,
            curvature,
            tip_value: DVector::from_fn(p, |m, _| tips[m][0]),
            tip_slope: DVector::from_fn(p, |m, _| tips[m][1]),
        }
    }
}

/// Gram matrix G_ab = ∫₀ᴸ f_a f_b dx of the functions {1, x, shapes...} and their
/// integrals ∫₀ᴸ f_a dx: the constant link-inertia integrals of the dynamics.
pub fn gram_with_rigid(shapes: &[ShapeFunction], length: f64) -> (DMatrix<f64>, DVector<f64>) {
    let s = sample(shapes, length, INTEGRAL_POINTS);
    let nb = 2 + shapes.len();
    let f = |a: usize, i: usize| -> f64 {
        match a {
            0 => 1.0,
            1 => s.x[i],
            _ => s.eval[a - 2][i][0],
        }
    };
    let quad = |g: &dyn Fn(usize) -> f64| -> f64 { (0..s.x.len()).map(|i| s.w[i] * g(i)).sum() };
    let gram = DMatrix::from_fn(nb, nb, |a, b| quad(&|i| f(a, i) * f(b, i)));
    let ints = DVector::from_fn(nb, |a, _| quad(&|i| f(a, i)));
    (gram, ints)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::shape::{Family, TipRatios};
    use crate::link::shape_set::ShapeSet;

    fn shapes(set: &str, r: f64) -> Vec<ShapeFunction> {
        ShapeSet::parse(set)
            .unwrap()
            .build(TipRatios::mass_only(r), 0.23)
            .unwrap()
    }

    #[test]
    fn doubling_the_points_changes_nothing() {
        for set in [
            "fixed-fixed:1,fixed-fixed:2,fixed-fixed:3,fixed-fixed:4,fixed-fixed:5,fixed-fixed:6,fixed-fixed:7",
            "fixed-mass:1,fixed-mass:2,fixed-mass:6,fixed-pinned:1",
            "pinned-mass:1,pinned-mass:6,pinned-free:6,pinned-pinned:6",
        ] {
            let sh = shapes(set, 50.0);
            let a = ShapeIntegrals::with_points(&sh, 0.23, INTEGRAL_POINTS);
            let b = ShapeIntegrals::with_points(&sh, 0.23, 2 * INTEGRAL_POINTS);
            let rel = |x: &DMatrix<f64>, y: &DMatrix<f64>| (x - y).norm() / y.norm();
            assert!(rel(&a.mass, &b.mass) < 1e-13, "{set}");
            assert!(rel(&a.curvature, &b.curvature) < 1e-13, "{set}");
            assert!((&a.integral - &b.integral).norm() <= 1e-13 * b.integral.norm().max(1e-3));
            assert!(
                (&a.first_moment - &b.first_moment).norm()
                    <= 1e-13 * b.first_moment.norm().max(1e-4)
            );
        }
    }

    #[test]
    fn normalisation_and_closed_forms() {
        // Pinned-pinned: φ_k = √2 sin(kπx/L): ∫φ² = L, ∫φ''² = L (kπ/L)⁴, ∫φ = √2 L(1−cos kπ)/(kπ).
        let l = 0.23;
        let sh = shapes("pinned-pinned:1,pinned-pinned:2,pinned-pinned:3", 0.0);
        let ints = ShapeIntegrals::new(&sh, l);
        for k in 0..3 {
            let kk = (k + 1) as f64 * std::f64::consts::PI;
            assert!((ints.mass[(k, k)] - l).abs() < 1e-14);
            let c = l * (kk / l).powi(4);
            assert!((ints.curvature[(k, k)] - c).abs() < 1e-11 * c);
            let i = 2f64.sqrt() * l * (1.0 - kk.cos()) / kk;
            assert!((ints.integral[k] - i).abs() < 1e-14);
            for m in 0..k {
                assert!(ints.mass[(k, m)].abs() < 1e-14);
            }
            assert!(ints.tip_value[k].abs() < 1e-14);
        }
        // Exact modes: ∫φ_m''φ_n'' = β⁴ ∫φ_mφ_n for the classical families (no tip terms).
        let sh = shapes("fixed-free:1,fixed-free:2,fixed-free:3", 0.0);
        let ints = ShapeIntegrals::new(&sh, l);
        for (m, shape) in sh.iter().enumerate() {
            let b4 = shape.beta().powi(4);
            assert!((ints.curvature[(m, m)] - b4 * l).abs() < 1e-10 * b4 * l);
        }
        let _ = Family::FixedFree;
    }

    #[test]
    fn gram_includes_rigid_functions() {
        let l = 0.23;
        let sh = shapes("fixed-mass:1,fixed-pinned:1", 2.0 / 3.0);
        let (g, ints) = gram_with_rigid(&sh, l);
        assert!((g[(0, 0)] - l).abs() < 1e-15);
        assert!((g[(0, 1)] - l * l / 2.0).abs() < 1e-15);
        assert!((g[(1, 1)] - l.powi(3) / 3.0).abs() < 1e-15);
        let si = ShapeIntegrals::new(&sh, l);
        assert!((g[(1, 2)] - si.first_moment[0]).abs() < 1e-15);
        assert!((ints[3] - si.integral[1]).abs() < 1e-15);
        assert!((g[(2, 3)] - si.mass[(0, 1)]).abs() < 1e-15);
        assert!((&g - g.transpose()).norm() == 0.0);
    }
}
