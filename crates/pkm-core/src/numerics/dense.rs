//! Column-major matrix–vector kernels for the hot loops of the linearised method: the
//! propagator product z ← Φ z + Γ g, the affine output map and the energy quadratic
//! forms. One rule makes them reproducible: every y[i] adds its column terms a_ic x_c
//! in increasing c, one rounding per product and one per sum, exactly as the loop
//! `for c { for i { y[i] += a[i + rows c] x[c] } }` does. The kernels are faster only
//! because they visit four columns per pass over y (one load and store of y instead of
//! four) and skip blocks of columns with x_c = 0, and the compiler vectorises over i: two rows
//! at a time with the x86-64 baseline (SSE2), four where the processor has AVX (checked
//! at run time). Neither uses fused multiply–add, so both round alike: the same bits
//! with and without AVX.

/// y ← y + A x for the column-major A of `y.len()` rows and `x.len()` columns; a block
/// of four columns with x_c = 0 for all four is skipped (it adds nothing but, at most,
/// the sign of a zero).
pub fn add_matrix_vector(y: &mut [f64], a: &[f64], x: &[f64]) {
    assert_eq!(a.len(), y.len() * x.len(), "A must be rows × x.len()");
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the processor has AVX (checked just above).
        unsafe { add_matrix_vector_avx(y, a, x) };
        return;
    }
    add_matrix_vector_body(y, a, x);
}

/// [`add_matrix_vector_body`] compiled for AVX: the same operations in the same order,
/// four lanes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn add_matrix_vector_avx(y: &mut [f64], a: &[f64], x: &[f64]) {
    add_matrix_vector_body(y, a, x);
}

#[inline(always)]
fn add_matrix_vector_body(y: &mut [f64], a: &[f64], x: &[f64]) {
    let rows = y.len();
    if rows == 0 {
        return;
    }
    let mut columns = a.chunks_exact(rows).zip(x);
    let blocks = x.len() / 4;
    for _ in 0..blocks {
        let (Some((a0, &x0)), Some((a1, &x1)), Some((a2, &x2)), Some((a3, &x3))) = (
            columns.next(),
            columns.next(),
            columns.next(),
            columns.next(),
        ) else {
            unreachable!("x.len() / 4 blocks of four columns")
        };
        if x0 == 0.0 && x1 == 0.0 && x2 == 0.0 && x3 == 0.0 {
            continue;
        }
        // y ← (((y + a₀x₀) + a₁x₁) + a₂x₂) + a₃x₃
        for ((((yi, b0), b1), b2), b3) in y.iter_mut().zip(a0).zip(a1).zip(a2).zip(a3) {
            *yi = (((*yi + b0 * x0) + b1 * x1) + b2 * x2) + b3 * x3;
        }
    }
    for (ac, &xc) in columns {
        if xc != 0.0 {
            for (yi, ai) in y.iter_mut().zip(ac) {
                *yi += ai * xc;
            }
        }
    }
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
            add_matrix_vector_body(&mut baseline, &a, &x);
            assert_eq!(fast, plain, "{rows} × {cols}");
            assert_eq!(baseline, plain, "{rows} × {cols}, baseline path");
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
