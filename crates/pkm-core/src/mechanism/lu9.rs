//! LU decomposition with partial pivoting of the 9×9 constraint Jacobian H_dep, on the
//! stack: the kinematics factor it once or twice per right-hand side, so a fixed-size
//! kernel pays (nalgebra's generic LU costs several times more here).

use super::kinematics::{Mat9, Mat9xN, Vec9};

/// P H = L U of a 9×9 matrix (L unit lower, U upper, stored together, row-major).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lu9 {
    lu: [[f64; 9]; 9],
    perm: [usize; 9],
}

impl Lu9 {
    /// Factors `m`. Zero pivots are kept (see [`Lu9::pivot_ratio`]). Each elimination
    /// step is a function of its constant index (the loops unroll); the operations and
    /// their order are those of the plain row-by-row elimination.
    pub fn new(m: &Mat9) -> Self {
        let s = m.as_slice();
        let mut a: [[f64; 9]; 9] = std::array::from_fn(|r| std::array::from_fn(|c| s[r + 9 * c]));
        let mut perm = [0, 1, 2, 3, 4, 5, 6, 7, 8];
        eliminate::<0>(&mut a, &mut perm);
        eliminate::<1>(&mut a, &mut perm);
        eliminate::<2>(&mut a, &mut perm);
        eliminate::<3>(&mut a, &mut perm);
        eliminate::<4>(&mut a, &mut perm);
        eliminate::<5>(&mut a, &mut perm);
        eliminate::<6>(&mut a, &mut perm);
        eliminate::<7>(&mut a, &mut perm);
        eliminate::<8>(&mut a, &mut perm);
        Lu9 { lu: a, perm }
    }

    /// min |U_kk| / max |U_kk| (0 for a singular matrix).
    pub fn pivot_ratio(&self) -> f64 {
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for k in 0..9 {
            let p = self.lu[k][k].abs();
            lo = lo.min(p);
            hi = hi.max(p);
        }
        if hi > 0.0 { lo / hi } else { 0.0 }
    }

    fn solve_in_place(&self, b: &mut [f64; 9]) {
        let mut x: [f64; 9] = std::array::from_fn(|i| b[self.perm[i]]);
        let lu = &self.lu;
        forward::<0>(lu, &mut x);
        forward::<1>(lu, &mut x);
        forward::<2>(lu, &mut x);
        forward::<3>(lu, &mut x);
        forward::<4>(lu, &mut x);
        forward::<5>(lu, &mut x);
        forward::<6>(lu, &mut x);
        forward::<7>(lu, &mut x);
        forward::<8>(lu, &mut x);
        self.backward_in_place(&mut x);
        *b = x;
    }

    /// U x = y in place.
    fn backward_in_place(&self, x: &mut [f64; 9]) {
        let lu = &self.lu;
        backward::<8>(lu, x);
        backward::<7>(lu, x);
        backward::<6>(lu, x);
        backward::<5>(lu, x);
        backward::<4>(lu, x);
        backward::<3>(lu, x);
        backward::<2>(lu, x);
        backward::<1>(lu, x);
        backward::<0>(lu, x);
    }

    /// H⁻¹ b, or None if a pivot is zero.
    pub fn solve(&self, b: &Vec9) -> Option<Vec9> {
        if self.pivot_ratio() == 0.0 {
            return None;
        }
        let mut x = [0.0; 9];
        x.copy_from_slice(b.as_slice());
        self.solve_in_place(&mut x);
        Some(Vec9::from_column_slice(&x))
    }

    /// H⁻¹ as rows (`inv[r][c]`), or None if a pivot is zero.
    pub fn inverse(&self) -> Option<[[f64; 9]; 9]> {
        if self.pivot_ratio() == 0.0 {
            return None;
        }
        let mut inv = [[0.0; 9]; 9];
        for (i0, &c) in self.perm.iter().enumerate() {
            // P e_c = e_i0: the forward substitution starts at row i0 (the rows above
            // are zero; the sums skip their zero terms, the values are the same).
            let mut x = [0.0; 9];
            x[i0] = 1.0;
            for i in i0 + 1..9 {
                let s = self.lu[i][i0..i]
                    .iter()
                    .zip(&x[i0..i])
                    .map(|(l, v)| l * v)
                    .sum::<f64>();
                x[i] -= s;
            }
            self.backward_in_place(&mut x);
            for r in 0..9 {
                inv[r][c] = x[r];
            }
        }
        Some(inv)
    }

    /// B ← H⁻¹ B column by column; false if a pivot is zero.
    pub fn solve_mut(&self, b: &mut Mat9xN) -> bool {
        if self.pivot_ratio() == 0.0 {
            return false;
        }
        for mut col in b.column_iter_mut() {
            let mut x = [0.0; 9];
            x.copy_from_slice(col.as_slice());
            self.solve_in_place(&mut x);
            col.copy_from_slice(&x);
        }
        true
    }
}

/// Elimination step K of [`Lu9::new`]: the pivot row, then the rows below.
#[inline(always)]
fn eliminate<const K: usize>(a: &mut [[f64; 9]; 9], perm: &mut [usize; 9]) {
    let mut p = K;
    for r in K + 1..9 {
        if a[r][K].abs() > a[p][K].abs() {
            p = r;
        }
    }
    a.swap(K, p);
    perm.swap(K, p);
    let pivot = a[K][K];
    if pivot != 0.0 {
        let rk = a[K];
        for row in a[K + 1..].iter_mut() {
            let f = row[K] / pivot;
            row[K] = f;
            for c in K + 1..9 {
                row[c] -= f * rk[c];
            }
        }
    }
}

/// Row I of the forward substitution L y = P b (unit L).
#[inline(always)]
fn forward<const I: usize>(lu: &[[f64; 9]; 9], x: &mut [f64; 9]) {
    let s = lu[I][..I]
        .iter()
        .zip(&x[..I])
        .map(|(l, v)| l * v)
        .sum::<f64>();
    x[I] -= s;
}

/// Row I of the backward substitution U x = y.
#[inline(always)]
fn backward<const I: usize>(lu: &[[f64; 9]; 9], x: &mut [f64; 9]) {
    let row = &lu[I];
    let s = x[I]
        - row[I + 1..]
            .iter()
            .zip(&x[I + 1..])
            .map(|(l, v)| l * v)
            .sum::<f64>();
    x[I] = s / row[I];
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_like_nalgebra() {
        let m = Mat9::from_fn(|r, c| {
            ((r * 9 + c) as f64 * 0.37).sin() + if r == c { 3.0 } else { 0.0 }
        });
        let b = Vec9::from_fn(|r, _| (r as f64).cos());
        let x = Lu9::new(&m).solve(&b).unwrap();
        assert!((m * x - b).amax() < 1e-13);
        let mut bb = Mat9xN::from_fn(4, |r, c| (r as f64 + 2.0 * c as f64).sin());
        let orig = bb.clone();
        assert!(Lu9::new(&m).solve_mut(&mut bb));
        assert!((m * bb - orig).amax() < 1e-13);
        let inv = Lu9::new(&m).inverse().unwrap();
        let inv = Mat9::from_fn(|r, c| inv[r][c]);
        assert!((m * inv - Mat9::identity()).amax() < 1e-13);
    }

    #[test]
    fn pivots_and_singularity() {
        // Needs pivoting: zero on the diagonal.
        let mut m = Mat9::identity();
        m.swap_rows(0, 1);
        let x = Lu9::new(&m).solve(&Vec9::from_fn(|r, _| r as f64)).unwrap();
        assert_eq!(x[0], 1.0);
        assert_eq!(x[1], 0.0);
        let mut s = Mat9::identity();
        s[(4, 4)] = 0.0;
        let lu = Lu9::new(&s);
        assert_eq!(lu.pivot_ratio(), 0.0);
        assert!(lu.solve(&Vec9::zeros()).is_none());
    }
}
