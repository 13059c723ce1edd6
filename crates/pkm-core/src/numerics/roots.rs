//! Scalar root finding: bracketing on a grid and Brent's method.

use crate::error::{Error, Result};

/// Brent's method on a bracket [a, b] with f(a) f(b) ≤ 0, to an absolute tolerance `xtol`
/// on x. Returns the root.
pub fn brent(mut f: impl FnMut(f64) -> f64, a: f64, b: f64, xtol: f64) -> Result<f64> {
    let (mut a, mut b) = (a, b);
    let mut fa = f(a);
    let mut fb = f(b);
    if fa == 0.0 {
        return Ok(a);
    }
    if fb == 0.0 {
        return Ok(b);
    }
    if fa.signum() == fb.signum() || !fa.is_finite() || !fb.is_finite() {
        return Err(Error::Numerical(format!(
            "root not bracketed on [{a}, {b}]: f = {fa}, {fb}"
        )));
    }
    let mut c = a;
    let mut fc = fa;
    let mut d = b - a;
    let mut e = d;
    for _ in 0..200 {
        if fb.signum() == fc.signum() {
            c = a;
            fc = fa;
            d = b - a;
            e = d;
        }
        if fc.abs() < fb.abs() {
            a = b;
            b = c;
            c = a;
            fa = fb;
            fb = fc;
            fc = fa;
        }
        let tol = 2.0 * f64::EPSILON * b.abs() + 0.5 * xtol;
        let m = 0.5 * (c - b);
        if m.abs() <= tol || fb == 0.0 {
            return Ok(b);
        }
        if e.abs() >= tol && fa.abs() > fb.abs() {
            // Inverse quadratic interpolation or secant.
            let s = fb / fa;
            let (mut p, mut q);
            if a == c {
                p = 2.0 * m * s;
                q = 1.0 - s;
            } else {
                let qq = fa / fc;
                let r = fb / fc;
                p = s * (2.0 * m * qq * (qq - r) - (b - a) * (r - 1.0));
                q = (qq - 1.0) * (r - 1.0) * (s - 1.0);
            }
            if p > 0.0 {
                q = -q;
            } else {
                p = -p;
            }
            if 2.0 * p < (3.0 * m * q - (tol * q).abs()).min((e * q).abs()) {
                e = d;
                d = p / q;
            } else {
                d = m;
                e = m;
            }
        } else {
            d = m;
            e = m;
        }
        a = b;
        fa = fb;
        b += if d.abs() > tol { d } else { tol.copysign(m) };
        fb = f(b);
        if !fb.is_finite() {
            return Err(Error::Numerical(format!(
                "non-finite function value at x = {b}"
            )));
        }
    }
    Err(Error::Numerical(format!(
        "Brent's method did not converge near x = {b}"
    )))
}

/// The first `count` sign changes of `f` on the grid x0, x0 + h, ... up to `x_max`, each
/// refined by Brent's method to `xtol`. Errors if fewer than `count` are found.
pub fn grid_roots(
    mut f: impl FnMut(f64) -> f64,
    x0: f64,
    h: f64,
    x_max: f64,
    count: usize,
    xtol: f64,
) -> Result<Vec<f64>> {
    let mut roots = Vec::with_capacity(count);
    let mut xa = x0;
    let mut fa = f(xa);
    let mut i = 1usize;
    while roots.len() < count {
        let xb = x0 + i as f64 * h;
        if xb > x_max {
            return Err(Error::Numerical(format!(
                "found only {} of {count} roots below {x_max}",
                roots.len()
            )));
        }
        let fb = f(xb);
        if !fb.is_finite() {
            return Err(Error::Numerical(format!(
                "non-finite function value at x = {xb}"
            )));
        }
        if fb == 0.0 {
            roots.push(xb);
            // Step past the exact root so that it is not found twice.
            i += 1;
            xa = x0 + i as f64 * h;
            fa = f(xa);
            i += 1;
            continue;
        }
        if fa.signum() != fb.signum() {
            roots.push(brent(&mut f, xa, xb, xtol)?);
        }
        xa = xb;
        fa = fb;
        i += 1;
    }
    Ok(roots)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brent_finds_cos_root() {
        let r = brent(f64::cos, 1.0, 2.0, 1e-14).unwrap();
        assert!((r - std::f64::consts::FRAC_PI_2).abs() < 1e-13);
    }

    #[test]
    fn grid_roots_of_sine_are_multiples_of_pi() {
        let r = grid_roots(f64::sin, 0.1, 0.01, 30.0, 6, 1e-13).unwrap();
        for (k, x) in r.iter().enumerate() {
            assert!((x - (k as f64 + 1.0) * std::f64::consts::PI).abs() < 1e-12);
        }
    }

    #[test]
    fn unbracketed_is_an_error() {
        assert!(brent(|x| x * x + 1.0, -1.0, 1.0, 1e-12).is_err());
        assert!(grid_roots(|x| x * x + 1.0, 0.0, 0.1, 1.0, 1, 1e-12).is_err());
    }
}
