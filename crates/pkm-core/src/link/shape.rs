//! Admissible shape functions of a flexible link (MODEL.md Sec. 3, eqs. 22–24).
//!
//! A shape is φ(x) = A sin βx + B cos βx + C sinh βx + D cosh βx (eq. 22), λ = βL.
//! The eight families combine a base condition at the revolute joint (pinned for the
//! in-plane direction, fixed for the out-of-plane direction) with a tip condition at the
//! spherical joint (free, pinned, fixed, or carrying the tip mass M and tip inertia J).
//!
//! Numerics. The same function space is spanned in two well-conditioned bases:
//! - λ > 1: {sin ξ, cos ξ, e^(ξ−λ), e^(−ξ)}, ξ = βx ∈ [0, λ], every entry bounded by 1,
//!   so shapes stay accurate for λ far beyond 25;
//! - λ ≤ 1: the Krylov–Duncan functions S, T, U, V (power series), which do not
//!   degenerate as λ → 0 (the first fixed-mass mode at large mass ratio).
//!
//! The frequency function is the determinant of the 4×4 boundary matrix in the
//! exponential basis; for λ ≤ 1 it is computed from the Krylov matrix divided by the
//! (positive, exactly known) determinant of the change of basis, so it is one
//! continuous function on (0, ∞) whose roots are exactly the eigenvalues.
//!
//! Normalisation: (1/L) ∫₀ᴸ φ² dx = 1. Sign rule: the first non-vanishing base
//! derivative is positive, φ'(0) > 0 for a pinned base, φ''(0) > 0 for a fixed base
//! (both never vanish for a non-trivial shape of these families).

use crate::error::{Error, Result, require_count};
use crate::numerics::quadrature::GaussLegendre;
use crate::numerics::roots::grid_roots;
use nalgebra::{Matrix4, Vector4};
use serde::Serialize;
use std::fmt;

/// Largest mode index k a family can be asked for (λ stays below about 27).
pub const MAX_MODE_INDEX: usize = 8;

/// Largest mass ratio or tip-inertia ratio accepted: the first fixed-mass root,
/// λ ≈ (3/μ)^(1/4), must stay above the root-search grid start.
pub const MAX_TIP_RATIO: f64 = 1e6;

/// Start, step and end of the λ grid that brackets the roots.
const GRID_START: f64 = 1e-3;
const GRID_STEP: f64 = 5e-3;
const GRID_END: f64 = 40.0;
/// Absolute tolerance of the refined roots.
const ROOT_XTOL: f64 = 1e-13;
/// Below this λ the Krylov basis is used.
const KRYLOV_LIMIT: f64 = 1.0;

/// Boundary condition at one end of a link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum EndCondition {
    /// φ = 0, φ'' = 0.
    Pinned,
    /// φ = 0, φ' = 0 (clamped).
    Fixed,
    /// φ'' = 0, φ''' = 0.
    Free,
    /// EI φ'' = J ω² φ', EI φ''' = −M ω² φ (tip mass M, tip rotary inertia J).
    Mass,
}

/// Direction of link bending a family belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Direction {
    /// In the plane of link and column; pinned at the revolute joint.
    InPlane,
    /// Normal to that plane; clamped at the revolute joint.
    OutOfPlane,
}

impl Direction {
    /// "in-plane" / "out-of-plane".
    pub fn name(self) -> &'static str {
        match self {
            Direction::InPlane => "in-plane",
            Direction::OutOfPlane => "out-of-plane",
        }
    }

    /// Base condition at the revolute joint for this direction (eqs. 5, 7).
    pub fn base(self) -> EndCondition {
        match self {
            Direction::InPlane => EndCondition::Pinned,
            Direction::OutOfPlane => EndCondition::Fixed,
        }
    }
}

/// The eight shape-function families of the paper (Sec. 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Family {
    /// In-plane, free tip (has the rigid root λ = 0, excluded).
    PinnedFree,
    /// In-plane, pinned tip.
    PinnedPinned,
    /// In-plane, clamped tip.
    PinnedFixed,
    /// In-plane, tip mass (has the rigid root λ = 0, excluded).
    PinnedMass,
    /// Out-of-plane, free tip (cantilever).
    FixedFree,
    /// Out-of-plane, pinned tip.
    FixedPinned,
    /// Out-of-plane, clamped tip.
    FixedFixed,
    /// Out-of-plane, tip mass.
    FixedMass,
}

impl Family {
    /// All families, in-plane first.
    pub const ALL: [Family; 8] = [
        Family::PinnedFree,
        Family::PinnedPinned,
        Family::PinnedFixed,
        Family::PinnedMass,
        Family::FixedFree,
        Family::FixedPinned,
        Family::FixedFixed,
        Family::FixedMass,
    ];

    /// The families of one direction.
    pub fn of_direction(direction: Direction) -> [Family; 4] {
        match direction {
            Direction::InPlane => [
                Family::PinnedFree,
                Family::PinnedPinned,
                Family::PinnedFixed,
                Family::PinnedMass,
            ],
            Direction::OutOfPlane => [
                Family::FixedFree,
                Family::FixedPinned,
                Family::FixedFixed,
                Family::FixedMass,
            ],
        }
    }

    /// Name as used in shape-set strings, e.g. "fixed-mass".
    pub fn name(self) -> &'static str {
        match self {
            Family::PinnedFree => "pinned-free",
            Family::PinnedPinned => "pinned-pinned",
            Family::PinnedFixed => "pinned-fixed",
            Family::PinnedMass => "pinned-mass",
            Family::FixedFree => "fixed-free",
            Family::FixedPinned => "fixed-pinned",
            Family::FixedFixed => "fixed-fixed",
            Family::FixedMass => "fixed-mass",
        }
    }

    /// Parses a family name; accepts '-' or '_' as separator.
    pub fn parse(text: &str) -> Result<Family> {
        let t = text.trim().to_ascii_lowercase().replace('_', "-");
        Family::ALL
            .into_iter()
            .find(|f| f.name() == t)
            .ok_or_else(|| {
                Error::parameter(
                    "shape family",
                    format!("'{text}'"),
                    "unknown; expected one of pinned-free, pinned-pinned, pinned-fixed, \
                     pinned-mass, fixed-free, fixed-pinned, fixed-fixed, fixed-mass",
                )
            })
    }

    /// Direction of bending the family models.
    pub fn direction(self) -> Direction {
        match self {
            Family::PinnedFree
            | Family::PinnedPinned
            | Family::PinnedFixed
            | Family::PinnedMass => Direction::InPlane,
            _ => Direction::OutOfPlane,
        }
    }

    /// Condition at the revolute joint (x = 0).
    pub fn base(self) -> EndCondition {
        self.direction().base()
    }

    /// Condition at the spherical joint (x = L).
    pub fn tip(self) -> EndCondition {
        match self {
            Family::PinnedFree | Family::FixedFree => EndCondition::Free,
            Family::PinnedPinned | Family::FixedPinned => EndCondition::Pinned,
            Family::PinnedFixed | Family::FixedFixed => EndCondition::Fixed,
            Family::PinnedMass | Family::FixedMass => EndCondition::Mass,
        }
    }

    /// Whether the shapes depend on the tip mass and inertia.
    pub fn depends_on_tip(self) -> bool {
        self.tip() == EndCondition::Mass
    }
}

impl fmt::Display for Family {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Tip mass and tip rotary inertia in the nondimensional form of eq. (24):
/// μ = M/m (the mass ratio r) and j = J/(m L²).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TipRatios {
    /// μ = r = M/m.
    pub mass_ratio: f64,
    /// j = J/(m L²).
    pub inertia_ratio: f64,
}

impl TipRatios {
    /// No tip mass or inertia.
    pub const NONE: TipRatios = TipRatios {
        mass_ratio: 0.0,
        inertia_ratio: 0.0,
    };

    /// Tip mass ratio r with no tip inertia.
    pub fn mass_only(mass_ratio: f64) -> Self {
        TipRatios {
            mass_ratio,
            inertia_ratio: 0.0,
        }
    }

    /// Checks 0 ≤ μ, j ≤ [`MAX_TIP_RATIO`].
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("mass ratio r", self.mass_ratio),
            ("tip inertia ratio j", self.inertia_ratio),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::parameter(name, v, "must be finite and >= 0"));
            }
            if v > MAX_TIP_RATIO {
                return Err(Error::parameter(
                    name,
                    v,
                    format!("must not exceed {MAX_TIP_RATIO:e}"),
                ));
            }
        }
        Ok(())
    }
}

/// Which basis a shape's coefficients refer to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
enum Basis {
    /// {sin ξ, cos ξ, e^(ξ−λ), e^(−ξ)}.
    Exponential,
    /// Krylov–Duncan {S, T, U, V}.
    Krylov,
}

impl Basis {
    fn for_lambda(lambda: f64) -> Basis {
        if lambda > KRYLOV_LIMIT {
            Basis::Exponential
        } else {
            Basis::Krylov
        }
    }
}

/// `d[n][k]` = n-th ξ-derivative of basis function k at ξ, for n = 0..3.
fn basis_derivatives(basis: Basis, lambda: f64, xi: f64) -> [[f64; 4]; 4] {
    match basis {
        Basis::Exponential => {
            let (s, c) = xi.sin_cos();
            let e3 = (xi - lambda).exp();
            let e4 = (-xi).exp();
            [
                [s, c, e3, e4],
                [c, -s, e3, -e4],
                [-s, -c, e3, e4],
                [-c, s, e3, -e4],
            ]
        }
        Basis::Krylov => {
            let [s, t, u, v] = krylov(xi);
            // S' = V, T' = S, U' = T, V' = U.
            [[s, t, u, v], [v, s, t, u], [u, v, s, t], [t, u, v, s]]
        }
    }
}

/// Krylov–Duncan functions S = (cosh + cos)/2, T = (sinh + sin)/2, U = (cosh − cos)/2,
/// V = (sinh − sin)/2 at ξ, by their power series for |ξ| ≤ 2 (no cancellation).
fn krylov(xi: f64) -> [f64; 4] {
    if xi.abs() > 2.0 {
        let (s, c) = xi.sin_cos();
        let (sh, ch) = (xi.sinh(), xi.cosh());
        return [
            (ch + c) / 2.0,
            (sh + s) / 2.0,
            (ch - c) / 2.0,
            (sh - s) / 2.0,
        ];
    }
    let mut out = [0.0; 4];
    // Term ξ^n/n! contributes to function n mod 4.
    let mut term = 1.0;
    for n in 0..60 {
        if n > 0 {
            term *= xi / n as f64;
        }
        out[n % 4] += term;
        if n > 8 && term.abs() < 1e-18 * out[n % 4].abs().max(1e-300) {
            break;
        }
    }
    out
}

/// Boundary-row weights w_n of Σ w_n φ⁽ⁿ⁾/βⁿ for an end condition at eigenvalue λ.
fn condition_rows(cond: EndCondition, lambda: f64, tip: TipRatios) -> [[f64; 4]; 2] {
    match cond {
        EndCondition::Pinned => [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]],
        EndCondition::Fixed => [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]],
        EndCondition::Free => [[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]],
        // φ''/β² − j λ³ φ'/β = 0 and φ'''/β³ + μ λ φ = 0 (eq. 24).
        EndCondition::Mass => [
            [0.0, -tip.inertia_ratio * lambda.powi(3), 1.0, 0.0],
            [tip.mass_ratio * lambda, 0.0, 0.0, 1.0],
        ],
    }
}

/// The 4×4 boundary matrix of a family at λ in the given basis.
fn boundary_matrix(family: Family, tip: TipRatios, lambda: f64, basis: Basis) -> Matrix4<f64> {
    let mut m = Matrix4::zeros();
    let ends = [(family.base(), 0.0), (family.tip(), lambda)];
    for (e, (cond, xi)) in ends.into_iter().enumerate() {
        let d = basis_derivatives(basis, lambda, xi);
        for (r, w) in condition_rows(cond, lambda, tip).iter().enumerate() {
            for k in 0..4 {
                m[(2 * e + r, k)] = (0..4).map(|n| w[n] * d[n][k]).sum();
            }
        }
    }
    m
}

/// Determinant of the change of basis from the exponential to the Krylov functions:
/// [S T U V] = [sin cos e3 e4] P, det P = e^λ det(P₀)/64 > 0 … computed once here.
fn krylov_change_of_basis_det(lambda: f64) -> f64 {
    // Rows: coefficients of sin, cos, e^(ξ−λ) (times e^λ/4), e^(−ξ) in S, T, U, V.
    let p0 = Matrix4::new(
        0.0, 1.0, 0.0, -1.0, // sin
        1.0, 0.0, -1.0, 0.0, // cos
        1.0, 1.0, 1.0, 1.0, // e3 · (e^λ/4)
        1.0, -1.0, 1.0, -1.0, // e4 · (1/4)
    );
    // det P = (1/2)(1/2)(e^λ/4)(1/4) det P₀.
    p0.determinant() * lambda.exp() / 64.0
}

/// The frequency function of a family: det of the boundary matrix in the exponential
/// basis (continuous in λ > 0; its zeros are the eigenvalues λ_k).
pub fn frequency_function(family: Family, tip: TipRatios, lambda: f64) -> f64 {
    match Basis::for_lambda(lambda) {
        Basis::Exponential => {
            boundary_matrix(family, tip, lambda, Basis::Exponential).determinant()
        }
        Basis::Krylov => {
            boundary_matrix(family, tip, lambda, Basis::Krylov).determinant()
                / krylov_change_of_basis_det(lambda)
        }
    }
}

/// The first `count` positive eigenvalues λ_k = β_k L of a family (λ = 0 excluded).
pub fn eigenvalues(family: Family, tip: TipRatios, count: usize) -> Result<Vec<f64>> {
    tip.validate()?;
    let tip = if family.depends_on_tip() {
        tip
    } else {
        TipRatios::NONE
    };
    grid_roots(
        |l| frequency_function(family, tip, l),
        GRID_START,
        GRID_STEP,
        GRID_END,
        count,
        ROOT_XTOL,
    )
}

/// Checks a mode index k (1-based).
pub fn validate_mode_index(k: usize) -> Result<()> {
    require_count("mode index k", k, MAX_MODE_INDEX).map(|_| ())
}

/// One admissible shape function: the k-th mode of a family, on a link of length L.
#[derive(Debug, Clone, Serialize)]
pub struct ShapeFunction {
    /// Family of the shape.
    pub family: Family,
    /// Mode index k (1-based) within the family.
    pub k: usize,
    /// Eigenvalue λ = βL.
    pub lambda: f64,
    /// Link length L (m).
    pub length: f64,
    /// Tip ratios the shape was computed for (NONE for tip-independent families).
    pub tip: TipRatios,
    basis: Basis,
    coefficients: [f64; 4],
}

impl ShapeFunction {
    /// The k-th mode of `family` on a link of length `length`, for the tip ratios `tip`
    /// (used only by the -mass families).
    pub fn new(family: Family, k: usize, tip: TipRatios, length: f64) -> Result<Self> {
        validate_mode_index(k)?;
        crate::error::require_positive("link.L", length)?;
        tip.validate()?;
        let tip = if family.depends_on_tip() {
            tip
        } else {
            TipRatios::NONE
        };
        let lambda = eigenvalues(family, tip, k)?[k - 1];
        Self::at_eigenvalue(family, k, tip, length, lambda)
    }

    /// The shape for a known eigenvalue λ (coefficients from the null space).
    fn at_eigenvalue(
        family: Family,
        k: usize,
        tip: TipRatios,
        length: f64,
        lambda: f64,
    ) -> Result<Self> {
        let basis = Basis::for_lambda(lambda);
        let b = boundary_matrix(family, tip, lambda, basis);
        let svd = b.svd(false, true);
        let v_t = svd
            .v_t
            .ok_or_else(|| Error::Numerical("SVD of the boundary matrix failed".into()))?;
        let (imin, smin) = svd
            .singular_values
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, s)| (i, *s))
            .unwrap_or((0, f64::NAN));
        let smax = svd.singular_values.max();
        if smin.is_nan() || smin > 1e-8 * smax {
            return Err(Error::Numerical(format!(
                "{family} mode {k}: boundary matrix not singular at λ = {lambda} \
                 (σ_min/σ_max = {})",
                smin / smax
            )));
        }
        let c: Vector4<f64> = v_t.row(imin).transpose();
        let mut shape = ShapeFunction {
            family,
            k,
            lambda,
            length,
            tip,
            basis,
            coefficients: [c[0], c[1], c[2], c[3]],
        };
        // Normalise (1/λ) ∫₀^λ Φ(ξ)² dξ = 1 and apply the sign rule.
        let gl = GaussLegendre::new(NORMALISATION_POINTS);
        let mean_square =
            gl.integrate(0.0, lambda, |xi| shape.nondimensional(xi)[0].powi(2)) / lambda;
        let base = shape.nondimensional(0.0);
        let sign_derivative = match family.base() {
            EndCondition::Pinned => base[1],
            _ => base[2],
        };
        let scale = sign_derivative.signum() / mean_square.sqrt();
        for c in shape.coefficients.iter_mut() {
            *c *= scale;
        }
        Ok(shape)
    }

    /// Φ and its first three ξ-derivatives at ξ = βx.
    fn nondimensional(&self, xi: f64) -> [f64; 4] {
        let d = basis_derivatives(self.basis, self.lambda, xi);
        let c = &self.coefficients;
        [0, 1, 2, 3].map(|n| d[n][0] * c[0] + d[n][1] * c[1] + d[n][2] * c[2] + d[n][3] * c[3])
    }

    /// β = λ/L (1/m).
    pub fn beta(&self) -> f64 {
        self.lambda / self.length
    }

    /// φ(x), φ'(x), φ''(x), φ'''(x) at arc length x ∈ [0, L] (dimensional derivatives).
    pub fn eval(&self, x: f64) -> [f64; 4] {
        let beta = self.beta();
        let d = self.nondimensional(beta * x);
        [d[0], d[1] * beta, d[2] * beta * beta, d[3] * beta.powi(3)]
    }

    /// φ(x).
    pub fn value(&self, x: f64) -> f64 {
        self.eval(x)[0]
    }

    /// Boundary residuals of the family's four conditions (nondimensional), for checks.
    pub fn boundary_residuals(&self) -> [f64; 4] {
        let b = boundary_matrix(self.family, self.tip, self.lambda, self.basis);
        let c = Vector4::from(self.coefficients);
        let r = b * c;
        [r[0], r[1], r[2], r[3]]
    }
}

/// Gauss–Legendre points of the normalisation integral (exact to round-off for λ ≤ 40).
const NORMALISATION_POINTS: usize = 96;

/// The tip mass ratios r that the tests of the frequency equations cover: none, and the
/// paper's range 1/300 to 50 with 1/3, 2/3 and the recommendation switch 10/3 between.
#[cfg(test)]
pub(crate) const TESTED_MASS_RATIOS: [f64; 6] =
    [0.0, 1.0 / 300.0, 1.0 / 3.0, 2.0 / 3.0, 10.0 / 3.0, 50.0];

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn lam(f: Family, tip: TipRatios, n: usize) -> Vec<f64> {
        eigenvalues(f, tip, n).unwrap()
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn oracle_eigenvalues_of_model_md() {
        let none = TipRatios::NONE;
        let cases: Vec<(Family, TipRatios, Vec<f64>)> = vec![
            (Family::FixedFree, none, vec![1.875104, 4.694091]),
            (Family::FixedPinned, none, vec![3.926602, 7.068583]),
            (Family::PinnedFixed, none, vec![3.926602, 7.068583]),
            (Family::PinnedFree, none, vec![3.926602, 7.068583]),
            (Family::FixedFixed, none, vec![4.730041, 7.853205]),
            (Family::PinnedPinned, none, vec![PI, 2.0 * PI]),
            (
                Family::FixedMass,
                TipRatios::mass_only(1.0),
                vec![1.247917, 4.031139],
            ),
            (
                Family::FixedMass,
                TipRatios::mass_only(10.0),
                vec![0.735782],
            ),
            (
                Family::PinnedMass,
                TipRatios::mass_only(1.0),
                vec![3.273286, 6.355985],
            ),
        ];
        for (f, tip, expected) in cases {
            let got = lam(f, tip, expected.len());
            for (g, e) in got.iter().zip(&expected) {
                assert!(close(*g, *e, 1e-6), "{f} μ={}: {g} vs {e}", tip.mass_ratio);
            }
        }
    }

    #[test]
    fn roots_match_closed_form_frequency_equations() {
        // Classical frequency equations, to 1e-12.
        for (k, l) in lam(Family::FixedFree, TipRatios::NONE, 6)
            .iter()
            .enumerate()
        {
            let g = 1.0 / l.cosh() + l.cos(); // 1 + cos cosh = 0
            assert!(g.abs() < 1e-12, "fixed-free k={k}: {g}");
        }
        for l in lam(Family::FixedFixed, TipRatios::NONE, 6) {
            let g = l.cos() - 1.0 / l.cosh(); // cos cosh = 1
            assert!(g.abs() < 1e-12, "fixed-fixed: {g}");
        }
        for l in lam(Family::FixedPinned, TipRatios::NONE, 6) {
            assert!((l.tan() - l.tanh()).abs() < 1e-10, "fixed-pinned {l}");
        }
        for (k, l) in lam(Family::PinnedPinned, TipRatios::NONE, 6)
            .iter()
            .enumerate()
        {
            assert!(close(*l, (k as f64 + 1.0) * PI, 1e-12), "pinned-pinned {l}");
        }
    }

    #[test]
    fn no_root_skipped_or_duplicated() {
        // Without tip inertia, consecutive roots are separated by about π for every family
        // and any tip mass (a skipped root would leave a gap of about 2π). With tip
        // inertia the finite-element reference checks the root count (fe.rs).
        for f in Family::ALL {
            for r in TESTED_MASS_RATIOS.into_iter().chain([1e4]) {
                let tip = TipRatios::mass_only(r);
                let l = lam(f, tip, MAX_MODE_INDEX);
                for w in l.windows(2) {
                    let gap = w[1] - w[0];
                    assert!(gap > 2.0 && gap < 5.0, "{f} r={r}: gap {gap} in {l:?}");
                }
                assert!(l[0] > 0.0);
            }
        }
    }

    #[test]
    fn shape_is_normalised_signed_and_satisfies_its_boundary_conditions() {
        let length = 0.23;
        for f in Family::ALL {
            for k in 1..=6 {
                let s = ShapeFunction::new(f, k, TipRatios::mass_only(0.5), length).unwrap();
                let gl = GaussLegendre::new(200);
                let ms = gl.integrate(0.0, length, |x| s.value(x).powi(2)) / length;
                assert!(close(ms, 1.0, 1e-12), "{f} {k}: mean square {ms}");
                let base = s.eval(0.0);
                let sign = if f.base() == EndCondition::Pinned {
                    base[1]
                } else {
                    base[2]
                };
                assert!(sign > 0.0, "{f} {k}: sign rule");
                for r in s.boundary_residuals() {
                    assert!(r.abs() < 1e-9, "{f} {k}: residual {r}");
                }
            }
        }
    }

    #[test]
    fn shapes_are_accurate_up_to_lambda_25() {
        // Fixed-fixed mode 7 has λ ≈ 23.56; check the ODE φ'''' = β⁴ φ through finite
        // differences of φ''' and the boundary values against the closed form.
        let s = ShapeFunction::new(Family::FixedFixed, 7, TipRatios::NONE, 1.0).unwrap();
        assert!(s.lambda > 23.0 && s.lambda < 25.0);
        let b4 = s.beta().powi(4);
        for x in [0.1, 0.5, 0.9, 0.99] {
            let h = 1e-5;
            let d4 = (s.eval(x + h)[3] - s.eval(x - h)[3]) / (2.0 * h);
            let rel = (d4 - b4 * s.value(x)).abs() / (b4 * 2.0);
            assert!(rel < 1e-6, "x={x}: {rel}");
        }
        // Closed form: φ ∝ (cosh βx − cos βx) − σ (sinh βx − sin βx), σ = (cosh λ − cos λ)/(sinh λ − sin λ).
        let l = s.lambda;
        let sigma = (l.cosh() - l.cos()) / (l.sinh() - l.sin());
        let cf = |x: f64| {
            let b = s.beta() * x;
            (b.cosh() - b.cos()) - sigma * (b.sinh() - b.sin())
        };
        let scale = s.value(0.3) / cf(0.3);
        for x in [0.05, 0.2, 0.5, 0.7] {
            assert!((s.value(x) - scale * cf(x)).abs() < 1e-6, "x={x}");
        }
        // Tip values of a clamped-clamped beam are zero.
        let tip = s.eval(1.0);
        assert!(tip[0].abs() < 1e-11 && tip[1].abs() < 1e-9, "{tip:?}");
    }

    #[test]
    fn mass_families_tend_to_free_as_r_goes_to_zero() {
        let tiny = TipRatios::mass_only(1e-9);
        for (m, free) in [
            (Family::FixedMass, Family::FixedFree),
            (Family::PinnedMass, Family::PinnedFree),
        ] {
            let a = lam(m, tiny, 6);
            let b = lam(free, TipRatios::NONE, 6);
            for (x, y) in a.iter().zip(&b) {
                assert!((x - y).abs() < 1e-7, "{m}: {x} vs {y}");
            }
            let exact0 = lam(m, TipRatios::NONE, 6);
            for (x, y) in exact0.iter().zip(&b) {
                assert!((x - y).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn mass_families_at_large_r() {
        let big = TipRatios::mass_only(1e6);
        let pm = lam(Family::PinnedMass, big, 6);
        let pp = lam(Family::PinnedPinned, TipRatios::NONE, 6);
        for (x, y) in pm.iter().zip(&pp) {
            assert!(
                (x - y).abs() / y < 1e-5,
                "pinned-mass {x} vs pinned-pinned {y}"
            );
        }
        let fm = lam(Family::FixedMass, big, 7);
        let fp = lam(Family::FixedPinned, TipRatios::NONE, 6);
        // First fixed-mass root falls to 0 like (3/μ)^(1/4).
        assert!(
            (fm[0] - (3.0f64 / 1e6).powf(0.25)).abs() < 1e-3,
            "{}",
            fm[0]
        );
        for k in 0..6 {
            assert!((fm[k + 1] - fp[k]).abs() / fp[k] < 1e-5, "k={k}");
        }
        // Monotone: the first fixed-mass root falls as r grows.
        let mut prev = f64::INFINITY;
        for r in [0.0, 0.01, 0.1, 1.0, 10.0, 100.0] {
            let l = lam(Family::FixedMass, TipRatios::mass_only(r), 1)[0];
            assert!(l < prev);
            prev = l;
        }
    }

    #[test]
    fn exact_modes_are_orthogonal_in_the_tip_mass_inner_product() {
        // ∫ φ_m φ_n dx + μ L φ_m(L) φ_n(L) + j L³ φ_m'(L) φ_n'(L) = 0 for m ≠ n.
        let length = 0.23;
        let gl = GaussLegendre::new(200);
        for (f, tip) in [
            (
                Family::FixedMass,
                TipRatios {
                    mass_ratio: 2.0 / 3.0,
                    inertia_ratio: 0.0,
                },
            ),
            (
                Family::FixedMass,
                TipRatios {
                    mass_ratio: 50.0,
                    inertia_ratio: 0.3,
                },
            ),
            (
                Family::PinnedMass,
                TipRatios {
                    mass_ratio: 1.0 / 3.0,
                    inertia_ratio: 0.05,
                },
            ),
            (Family::FixedFree, TipRatios::NONE),
            (Family::PinnedPinned, TipRatios::NONE),
        ] {
            let shapes: Vec<_> = (1..=5)
                .map(|k| ShapeFunction::new(f, k, tip, length).unwrap())
                .collect();
            for a in 0..5 {
                for b in 0..a {
                    let (sa, sb) = (&shapes[a], &shapes[b]);
                    let ip = gl.integrate(0.0, length, |x| sa.value(x) * sb.value(x))
                        + tip.mass_ratio * length * sa.value(length) * sb.value(length)
                        + tip.inertia_ratio
                            * length.powi(3)
                            * sa.eval(length)[1]
                            * sb.eval(length)[1];
                    assert!(ip.abs() < 1e-10 * length, "{f} ({a},{b}): {ip}");
                }
            }
        }
    }

    #[test]
    fn krylov_and_exponential_bases_agree() {
        // The frequency function is continuous across the basis switch at λ = 1.
        for f in Family::ALL {
            let tip = TipRatios {
                mass_ratio: 3.0,
                inertia_ratio: 0.1,
            };
            let a = frequency_function(f, tip, 1.0 - 1e-12);
            let b = frequency_function(f, tip, 1.0 + 1e-12);
            let e = boundary_matrix(f, tip, 0.7, Basis::Exponential).determinant();
            let k = frequency_function(f, tip, 0.7);
            assert!((a - b).abs() < 1e-9 * (a.abs() + 1e-3), "{f}: {a} {b}");
            assert!((e - k).abs() < 1e-9 * e.abs().max(1e-6), "{f}: {e} {k}");
        }
        // A shape in the Krylov basis (λ < 1) against the same shape computed in the
        // exponential basis.
        let tip = TipRatios::mass_only(50.0);
        let s = ShapeFunction::new(Family::FixedMass, 1, tip, 0.23).unwrap();
        assert!(s.lambda < 1.0);
        let b = boundary_matrix(Family::FixedMass, tip, s.lambda, Basis::Exponential);
        let svd = b.svd(false, true);
        let c = svd.v_t.unwrap().row(svd.singular_values.imin()).transpose();
        let mut e = s.clone();
        e.basis = Basis::Exponential;
        e.coefficients = [c[0], c[1], c[2], c[3]];
        let scale = s.value(0.23) / e.value(0.23);
        for x in [0.02, 0.1, 0.2] {
            assert!((s.value(x) - scale * e.value(x)).abs() < 1e-9, "x={x}");
        }
    }

    #[test]
    fn bad_input_is_refused_with_named_values() {
        let e = ShapeFunction::new(Family::FixedMass, 0, TipRatios::NONE, 0.23).unwrap_err();
        assert!(e.to_string().contains("mode index"), "{e}");
        let e = ShapeFunction::new(Family::FixedMass, 9, TipRatios::NONE, 0.23).unwrap_err();
        assert!(e.to_string().contains('9'), "{e}");
        let e =
            ShapeFunction::new(Family::FixedMass, 1, TipRatios::mass_only(-1.0), 0.23).unwrap_err();
        assert!(
            e.to_string().contains("mass ratio") && e.to_string().contains("-1"),
            "{e}"
        );
        let e = ShapeFunction::new(
            Family::FixedMass,
            1,
            TipRatios {
                mass_ratio: 0.0,
                inertia_ratio: f64::NAN,
            },
            0.23,
        )
        .unwrap_err();
        assert!(e.to_string().contains("tip inertia"), "{e}");
        let e = ShapeFunction::new(Family::FixedFree, 1, TipRatios::NONE, -0.2).unwrap_err();
        assert!(e.to_string().contains("link.L"), "{e}");
        assert!(Family::parse("fixed-massive").is_err());
        assert_eq!(Family::parse("Fixed_Mass").unwrap(), Family::FixedMass);
    }
}
