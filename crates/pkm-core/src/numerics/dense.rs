//! Column-major matrix–vector kernels for the hot loops of the linearised method: the
//! propagator product z ← Φ z + Γ g, the affine output map and the energy quadratic
//! forms. One rule makes them reproducible: every y[i] adds its column terms a_ic x_c
//! in increasing c, one rounding per product and one per sum, exactly as the loop
//! `for c { for i { y[i] += a[i + rows c] x[c] } }` does. The kernels are faster only
//! because they visit eight columns per pass over y (one load and store of y instead of
//! eight) and skip blocks of columns with x_c = 0, and they run over i two rows at a time
//! with the x86-64 baseline (SSE2, by the compiler), four where the processor has AVX
//! (checked at run time; by intrinsics). Neither uses fused multiply–add, so both round
//! alike: the same bits with and without AVX.

/// y ← y + A x for the column-major A of `y.len()` rows and `x.len()` columns; a block
/// of columns with x_c = 0 for all is skipped (it adds nothing but, at most, the sign of a
/// zero: none when y starts at +0).
pub fn add_matrix_vector(y: &mut [f64], a: &[f64], x: &[f64]) {
    add_matrix_vectors(y, &[(a, x)]);
}

/// y ← y + A₁ x₁ + A₂ x₂ + …, in this order (the same bits as one call of
/// [`add_matrix_vector`] per product), in one pass over y per eight columns.
pub fn add_matrix_vectors(y: &mut [f64], products: &[(&[f64], &[f64])]) {
    for (a, x) in products {
        assert_eq!(a.len(), y.len() * x.len(), "A must be rows × x.len()");
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the processor has AVX (checked just above).
        unsafe { add_matrix_vectors_avx(y, products) };
        return;
    }
    add_matrix_vectors_body::<false>(y, products);
}

/// [`add_matrix_vectors_body`] with AVX: the same operations in the same order, four
/// rows at a time.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn add_matrix_vectors_avx(y: &mut [f64], products: &[(&[f64], &[f64])]) {
    add_matrix_vectors_body::<true>(y, products);
}

/// Columns per pass over y.
const PASS: usize = 8;

/// Each product by passes of eight columns, then 4, 2, 1; a pass whose x_c are all zero
/// is skipped. `AVX` only from [`add_matrix_vectors_avx`].
#[inline(always)]
fn add_matrix_vectors_body<const AVX: bool>(y: &mut [f64], products: &[(&[f64], &[f64])]) {
    let rows = y.len();
    if rows == 0 {
        return;
    }
    for (a, x) in products {
        let (mut a, mut x): (&[f64], &[f64]) = (a, x);
        for width in [PASS, 4, 2, 1] {
            while x.len() >= width {
                let (xs, x_rest) = x.split_at(width);
                let (block, a_rest) = a.split_at(rows * width);
                if xs.iter().any(|&v| v != 0.0) {
                    match width {
                        PASS => pass::<PASS, AVX>(y, block, xs),
                        4 => pass::<4, AVX>(y, block, xs),
                        2 => pass::<2, AVX>(y, block, xs),
                        _ => pass::<1, AVX>(y, block, xs),
                    }
                }
                (a, x) = (a_rest, x_rest);
            }
        }
    }
}

/// y_i ← (((y_i + a_{i0}x₀) + a_{i1}x₁) + …) + a_{i,K−1}x_{K−1} for the K columns of the
/// column-major `block`.
#[inline(always)]
fn pass<const K: usize, const AVX: bool>(y: &mut [f64], block: &[f64], xs: &[f64]) {
    let rows = y.len();
    let columns: [&[f64]; K] = std::array::from_fn(|k| &block[rows * k..rows * (k + 1)]);
    let xs: [f64; K] = std::array::from_fn(|k| xs[k]);
    // SAFETY: AVX is true only in add_matrix_vectors_avx, called where the processor has
    // AVX.
    #[cfg(target_arch = "x86_64")]
    let done = if AVX {
        unsafe { pass_avx::<K>(y, &columns, &xs) }
    } else {
        0
    };
    #[cfg(not(target_arch = "x86_64"))]
    let done = 0;
    for i in done..rows {
        let mut v = y[i];
        for k in 0..K {
            v += columns[k][i] * xs[k];
        }
        y[i] = v;
    }
}

/// [`pass`] over the rows in blocks of four (AVX, no FMA); returns the rows done.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
fn pass_avx<const K: usize>(y: &mut [f64], columns: &[&[f64]; K], xs: &[f64; K]) -> usize {
    use std::arch::x86_64::*;
    let mut xv = [_mm256_setzero_pd(); K];
    for k in 0..K {
        xv[k] = _mm256_set1_pd(xs[k]);
    }
    let blocks = y.len() / 4;
    for b in 0..blocks {
        let r = 4 * b;
        // SAFETY: r + 4 ≤ y.len(), the length of every column (sliced by `pass`).
        unsafe {
            let mut acc = _mm256_loadu_pd(y.as_ptr().add(r));
            for k in 0..K {
                let a = _mm256_loadu_pd(columns[k].as_ptr().add(r));
                acc = _mm256_add_pd(acc, _mm256_mul_pd(a, xv[k]));
            }
            _mm256_storeu_pd(y.as_mut_ptr().add(r), acc);
        }
    }
    4 * blocks
}

/// The quadratic form xᵀ A x of a column-major square A: Σ_c x_c (A x)_c, with A x by
/// [`add_matrix_vector`] into `scratch` (length ≥ x.len()).
pub fn quadratic_form(a: &[f64], x: &[f64], scratch: &mut [f64]) -> f64 {
    let ax = &mut scratch[..x.len()];
    ax.fill(0.0);
    add_matrix_vector(ax, a, x);
    x.iter().zip(ax.iter()).map(|(xi, v)| xi * v).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The plain loop the kernels must reproduce bit for bit.
    fn column_by_column(y: &mut [f64], a: &[f64], x: &[f64]) {
        let rows = y.len();
        for (c, &xc) in x.iter().enumerate() {
            for i in 0..rows {
                y[i] += a[i + rows * c] * xc;
            }
        }
    }

    /// Deterministic values of mixed sign and magnitude (so that rounding differs with
    /// the order of the sums).
    fn values(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let u = (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                u * 10f64.powi(((s >> 3) % 7) as i32 - 3)
            })
            .collect()
    }

    #[test]
    fn matrix_vector_equals_the_column_by_column_loop_bit_for_bit() {
        for (rows, cols) in [(1, 1), (3, 4), (33, 45), (36, 36), (7, 13), (84, 93)] {
            let a = values(rows * cols, 1 + rows as u64);
            let mut x = values(cols, 7 + cols as u64);
            // Zeros at scattered places, so that the blocks of four are not aligned.
            for c in (0..cols).step_by(3) {
                x[c] = 0.0;
            }
            // and one whole block of four, which is skipped.
            if cols >= 12 {
                x[4..8].fill(0.0);
            }
            let y0 = values(rows, 99);
            let (mut fast, mut plain, mut baseline) = (y0.clone(), y0.clone(), y0);
            add_matrix_vector(&mut fast, &a, &x);
            column_by_column(&mut plain, &a, &x);
            // The x86-64 baseline path, also where the processor has AVX.
            add_matrix_vectors_body::<false>(&mut baseline, &[(&a, &x)]);
            assert_eq!(fast, plain, "{rows} × {cols}");
            assert_eq!(baseline, plain, "{rows} × {cols}, baseline path");
        }
    }

    #[test]
    fn consecutive_products_equal_the_column_by_column_loops_bit_for_bit() {
        // Column counts that leave every remainder of the passes of eight (and 4, 2, 1).
        for rows in [1, 5, 18, 33, 36] {
            let widths = [36, 10, 10, 3, 1, 7];
            let a: Vec<Vec<f64>> = (0..widths.len())
                .map(|k| values(rows * widths[k], 11 + k as u64))
                .collect();
            let mut x: Vec<Vec<f64>> = (0..widths.len())
                .map(|k| values(widths[k], 21 + k as u64))
                .collect();
            x[1][2] = 0.0;
            x[2].fill(0.0);
            x[2][9] = 1.5;
            let y0 = values(rows, 98);
            let products: Vec<(&[f64], &[f64])> =
                a.iter().zip(&x).map(|(a, x)| (&a[..], &x[..])).collect();
            let (mut fast, mut plain, mut baseline) = (y0.clone(), y0.clone(), y0);
            add_matrix_vectors(&mut fast, &products);
            add_matrix_vectors_body::<false>(&mut baseline, &products);
            for (a, x) in &products {
                column_by_column(&mut plain, a, x);
            }
            assert_eq!(fast, plain, "{rows} rows");
            assert_eq!(baseline, plain, "{rows} rows, baseline path");
        }
    }

    #[test]
    fn matrix_vector_is_a_matrix_vector_product() {
        // A 2 × 3 example by hand: [[1, 2, 3], [4, 5, 6]] (1, −1, 2) = (5, 11).
        let a = [1.0, 4.0, 2.0, 5.0, 3.0, 6.0];
        let mut y = [10.0, 20.0];
        add_matrix_vector(&mut y, &a, &[1.0, -1.0, 2.0]);
        assert_eq!(y, [15.0, 31.0]);
    }

    #[test]
    fn quadratic_form_by_hand_and_against_a_double_sum() {
        // [[2, 1], [1, 3]] at (1, 2): 2 + 2·2 + 3·4 = 18.
        let mut scratch = [0.0; 2];
        assert_eq!(
            quadratic_form(&[2.0, 1.0, 1.0, 3.0], &[1.0, 2.0], &mut scratch),
            18.0
        );
        let n = 18;
        let a = values(n * n, 5);
        let x = values(n, 6);
        let mut scratch = vec![0.0; n];
        let q = quadratic_form(&a, &x, &mut scratch);
        let direct: f64 = (0..n)
            .flat_map(|r| (0..n).map(move |c| (r, c)))
            .map(|(r, c)| x[r] * a[r + n * c] * x[c])
            .sum();
        assert!(
            (q - direct).abs() <= 1e-13 * direct.abs().max(1.0),
            "{q} {direct}"
        );
    }
}
