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
        // Written out, not a loop over the widths: the passes stay specialised whatever
        // the compiler decides to unroll.
        while x.len() >= PASS {
            next_pass::<PASS, AVX>(y, &mut a, &mut x);
        }
        if x.len() >= 4 {
            next_pass::<4, AVX>(y, &mut a, &mut x);
        }
        if x.len() >= 2 {
            next_pass::<2, AVX>(y, &mut a, &mut x);
        }
        if !x.is_empty() {
            next_pass::<1, AVX>(y, &mut a, &mut x);
        }
    }
}

/// The pass over the first K columns left in (a, x), skipped if their x_c are all zero;
/// moves (a, x) past them.
#[inline(always)]
fn next_pass<const K: usize, const AVX: bool>(y: &mut [f64], a: &mut &[f64], x: &mut &[f64]) {
    let (xs, x_rest) = x.split_at(K);
    let (block, a_rest) = a.split_at(y.len() * K);
    if xs.iter().any(|&v| v != 0.0) {
        pass::<K, AVX>(y, block, xs);
    }
    (*a, *x) = (a_rest, x_rest);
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

/// A column-major matrix by its nonzero entries, for y ← y + A x: the rows with one entry,
/// and the others in chunks of four rows (padded) that share a column set (a row joins a
/// set that includes its columns and at most a quarter more). Up to four chunks of a set
/// form a group that goes through its columns once: each x_c read once for sixteen rows.
/// A copy of the entries: built once per matrix.
#[derive(Debug, Clone, PartialEq)]
pub struct SparseMatrix {
    rows: usize,
    columns: usize,
    singles: Vec<(usize, usize, f64)>,
    groups: Vec<Group>,
}

/// Up to [`GROUP`] chunks of four rows each (`lens[k]` of them; the rest repeat the
/// chunk's first row and are not written) over one column set; `entries[c · K + k]` are
/// chunk k's four entries in its c-th column (zero in the padding), K = chunks.
#[derive(Debug, Clone, PartialEq)]
struct Group {
    rows: Vec<[usize; 4]>,
    lens: Vec<usize>,
    columns: Vec<usize>,
    entries: Vec<[f64; 4]>,
}

/// Chunks per group (four AVX accumulators).
const GROUP: usize = 4;

impl SparseMatrix {
    /// The matrix of `rows` rows in column-major `a` (a.len() a multiple of it).
    pub fn of(a: &[f64], rows: usize) -> Self {
        let columns = a.len().checked_div(rows).unwrap_or(0);
        let entry = |r: usize, c: usize| a[r + rows * c];
        let mut singles = Vec::new();
        // Column sets and their rows, the largest set first.
        let mut sets: Vec<(Vec<usize>, Vec<usize>)> = Vec::new();
        let mut many = Vec::new();
        for r in 0..rows {
            let own: Vec<usize> = (0..columns).filter(|&c| entry(r, c) != 0.0).collect();
            match own.len() {
                0 => {}
                1 => singles.push((r, own[0], entry(r, own[0]))),
                _ => many.push((r, own)),
            }
        }
        many.sort_by_key(|(r, own)| (std::cmp::Reverse(own.len()), *r));
        for (r, own) in many {
            // A row joins a set that holds its columns and at most a quarter more.
            match sets.iter_mut().find(|(set, _)| {
                set.len() - own.len() <= own.len() / 4
                    && own.iter().all(|c| set.binary_search(c).is_ok())
            }) {
                Some((_, members)) => members.push(r),
                None => sets.push((own, vec![r])),
            }
        }
        let mut groups = Vec::new();
        for (set, mut members) in sets {
            members.sort_unstable();
            for sixteen in members.chunks(4 * GROUP) {
                let chunks: Vec<&[usize]> = sixteen.chunks(4).collect();
                let rows: Vec<[usize; 4]> = chunks
                    .iter()
                    .map(|four| std::array::from_fn(|k| four.get(k).copied().unwrap_or(four[0])))
                    .collect();
                let entries =
                    set.iter()
                        .flat_map(|&c| {
                            chunks.iter().zip(&rows).map(move |(four, rs)| {
                                std::array::from_fn(|k| {
                                    if k < four.len() { entry(rs[k], c) } else { 0.0 }
                                })
                            })
                        })
                        .collect();
                groups.push(Group {
                    lens: chunks.iter().map(|four| four.len()).collect(),
                    rows,
                    columns: set.clone(),
                    entries,
                });
            }
        }
        SparseMatrix {
            rows,
            columns,
            singles,
            groups,
        }
    }

    /// Whether y ← y + A x has this matrix's shape (y.len() rows, x.len() columns).
    pub fn fits(&self, y: &[f64], x: &[f64]) -> bool {
        self.rows == y.len() && self.columns == x.len()
    }

    /// Multiply–adds of one product (the padding included).
    pub fn cost(&self) -> usize {
        self.singles.len()
            + self
                .groups
                .iter()
                .map(|g| 4 * g.rows.len() * g.columns.len())
                .sum::<usize>()
    }

    /// y ← y + A x: every y_i adds its terms a_ic x_c in increasing c as
    /// [`add_matrix_vector`] does, without the zeros of A (so the same bits for finite x,
    /// but for the sign of a zero y_i). Panics unless [`SparseMatrix::fits`].
    pub fn add_matrix_vector(&self, y: &mut [f64], x: &[f64]) {
        assert!(
            self.fits(y, x),
            "y and x must have the matrix's rows and columns"
        );
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the processor has AVX (checked just above).
            unsafe { self.add_avx(y, x) };
            return;
        }
        self.add_body::<false>(y, x);
    }

    /// [`SparseMatrix::add_body`] compiled with AVX (four lanes a chunk, no FMA).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn add_avx(&self, y: &mut [f64], x: &[f64]) {
        self.add_body::<true>(y, x);
    }

    /// The singles, then each group: its chunks' y_r, the terms of its columns in order,
    /// back. `AVX` only from [`SparseMatrix::add_avx`].
    #[inline(always)]
    fn add_body<const AVX: bool>(&self, y: &mut [f64], x: &[f64]) {
        for &(r, c, a) in &self.singles {
            y[r] += a * x[c];
        }
        for g in &self.groups {
            #[cfg(target_arch = "x86_64")]
            if AVX {
                // SAFETY: AVX is true only in add_avx, called where the processor has AVX;
                // rows < self.rows = y.len() and columns < self.columns = x.len() (built
                // so by `of`, checked by `fits`), entries has columns × chunks items.
                unsafe {
                    match g.rows.len() {
                        1 => group_avx::<1>(y, g, x),
                        2 => group_avx::<2>(y, g, x),
                        3 => group_avx::<3>(y, g, x),
                        _ => group_avx::<4>(y, g, x),
                    }
                }
                continue;
            }
            group_terms(y, g, x);
        }
    }
}

/// y_r ← (((y_r + a_{r c₀} x_{c₀}) + a_{r c₁} x_{c₁}) + …) over the group's columns, for
/// the rows of its chunks.
#[inline(always)]
fn group_terms(y: &mut [f64], g: &Group, x: &[f64]) {
    let chunks = g.rows.len();
    let mut acc = [[0.0; 4]; GROUP];
    for (a, rows) in acc.iter_mut().zip(&g.rows) {
        *a = rows.map(|r| y[r]);
    }
    for (&c, column) in g.columns.iter().zip(g.entries.chunks_exact(chunks)) {
        let xc = x[c];
        for (a, e) in acc.iter_mut().zip(column) {
            for i in 0..4 {
                a[i] += e[i] * xc;
            }
        }
    }
    for ((rows, &len), a) in g.rows.iter().zip(&g.lens).zip(&acc) {
        for (&r, v) in rows[..len].iter().zip(a) {
            y[r] = *v;
        }
    }
}

/// [`group_terms`] for K chunks in K AVX registers (no FMA: the same bits), x_c broadcast
/// once per column.
///
/// # Safety
/// AVX; K = g.rows.len(); every row < y.len(), every column < x.len(), g.entries.len() =
/// K · g.columns.len().
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
#[allow(clippy::needless_range_loop)] // k indexes the registers and the entries alike
unsafe fn group_avx<const K: usize>(y: &mut [f64], g: &Group, x: &[f64]) {
    use std::arch::x86_64::*;
    // SAFETY: the indices are in range (the caller's promise); loads and stores of four
    // f64 from and to arrays of four.
    unsafe {
        let (py, px, e) = (y.as_mut_ptr(), x.as_ptr(), g.entries.as_ptr());
        let rows = g.rows.as_ptr();
        let mut v: [__m256d; K] = std::array::from_fn(|k| {
            let r = *rows.add(k);
            _mm256_set_pd(*py.add(r[3]), *py.add(r[2]), *py.add(r[1]), *py.add(r[0]))
        });
        for (ci, &c) in g.columns.iter().enumerate() {
            let xc = _mm256_set1_pd(*px.add(c));
            for k in 0..K {
                let a = _mm256_loadu_pd((*e.add(K * ci + k)).as_ptr());
                v[k] = _mm256_add_pd(v[k], _mm256_mul_pd(a, xc));
            }
        }
        for k in 0..K {
            let mut out = [0.0; 4];
            _mm256_storeu_pd(out.as_mut_ptr(), v[k]);
            let r = *rows.add(k);
            for i in 0..*g.lens.get_unchecked(k) {
                *py.add(r[i]) = out[i];
            }
        }
    }
}

/// xᵀ A x of a symmetric column-major A from its upper triangle (half the products of
/// the full form Σ_rc x_r a_rc x_c): Σ_r x_r (a_rr x_r + 2 t_r) with t_r = Σ_{c>r} a_rc x_c summed in
/// increasing c. The rows go four at a time, each of the four lanes summing its rows, the
/// lanes added in order, then the rows past the last four; AVX does the four lanes in one
/// register (no FMA: the same bits without it).
pub fn symmetric_quadratic_form(a: &[f64], x: &[f64]) -> f64 {
    assert_eq!(a.len(), x.len() * x.len(), "A must be n × n");
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the processor has AVX (checked just above).
        return unsafe { symmetric_form_avx(a, x) };
    }
    symmetric_form_body::<false>(a, x)
}

/// [`symmetric_form_body`] with AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn symmetric_form_avx(a: &[f64], x: &[f64]) -> f64 {
    symmetric_form_body::<true>(a, x)
}

/// x_r (a_rr x_r + 2 t) of one row.
#[inline(always)]
fn row_term(a: &[f64], x: &[f64], r: usize, t: f64) -> f64 {
    x[r] * (a[r * (x.len() + 1)] * x[r] + 2.0 * t)
}

/// t_r = Σ_{c>r} a_rc x_c in increasing c.
#[inline(always)]
fn upper_row(a: &[f64], x: &[f64], r: usize) -> f64 {
    let n = x.len();
    (r + 1..n).fold(0.0, |acc, c| acc + a[r + n * c] * x[c])
}

/// The sum of [`symmetric_quadratic_form`]. `AVX` only from [`symmetric_form_avx`].
#[inline(always)]
fn symmetric_form_body<const AVX: bool>(a: &[f64], x: &[f64]) -> f64 {
    let n = x.len();
    let full = n / 4 * 4;
    let mut lanes = [0.0; 4];
    // SAFETY: AVX is true only in symmetric_form_avx, called where the processor has AVX;
    // full ≤ n, a.len() = n² (asserted by the caller).
    #[cfg(target_arch = "x86_64")]
    if AVX {
        lanes = unsafe { lanes_avx(a, x, full) };
    }
    if !AVX {
        for r0 in (0..full).step_by(4) {
            for (k, lane) in lanes.iter_mut().enumerate() {
                let r = r0 + k;
                *lane += row_term(a, x, r, upper_row(a, x, r));
            }
        }
    }
    let mut sum = ((lanes[0] + lanes[1]) + lanes[2]) + lanes[3];
    for r in full..n {
        sum += row_term(a, x, r, upper_row(a, x, r));
    }
    sum
}

/// The four lane sums over the rows 0 … full − 1 in one AVX register: per block of four
/// rows, t by columns in increasing c (the entries on and below the diagonal of the
/// block masked to +0, which adds nothing to a sum that starts at +0), then x (d x + 2 t).
///
/// # Safety
/// AVX; A is x.len() × x.len() and full ≤ x.len() a multiple of four.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
unsafe fn lanes_avx(a: &[f64], x: &[f64], full: usize) -> [f64; 4] {
    use std::arch::x86_64::*;
    let n = x.len();
    let mut out = [0.0; 4];
    // SAFETY: rows r0..r0 + 4 ≤ full ≤ n of columns c < n lie in A (n² entries); x and
    // the diagonal are read at indices < n and < n².
    unsafe {
        let (pa, px) = (a.as_ptr(), x.as_ptr());
        let term = |r0: usize, c: usize| {
            _mm256_mul_pd(
                _mm256_loadu_pd(pa.add(r0 + n * c)),
                _mm256_set1_pd(*px.add(c)),
            )
        };
        // Column r0 + j of the diagonal block reaches rows r0 … r0 + j − 1 (lanes < j).
        let lanes = |j: i64| {
            _mm256_castsi256_pd(_mm256_set_epi64x(
                -i64::from(j > 3),
                -i64::from(j > 2),
                -i64::from(j > 1),
                -1,
            ))
        };
        let two = _mm256_set1_pd(2.0);
        let mut sum = _mm256_setzero_pd();
        for r0 in (0..full).step_by(4) {
            let mut t = _mm256_setzero_pd();
            for j in 1..4 {
                t = _mm256_add_pd(t, _mm256_and_pd(term(r0, r0 + j), lanes(j as i64)));
            }
            for c in r0 + 4..n {
                t = _mm256_add_pd(t, term(r0, c));
            }
            let d = |k: usize| *pa.add((r0 + k) * (n + 1));
            let dv = _mm256_set_pd(d(3), d(2), d(1), d(0));
            let xv = _mm256_loadu_pd(px.add(r0));
            let inner = _mm256_add_pd(_mm256_mul_pd(dv, xv), _mm256_mul_pd(two, t));
            sum = _mm256_add_pd(sum, _mm256_mul_pd(xv, inner));
        }
        _mm256_storeu_pd(out.as_mut_ptr(), sum);
    }
    out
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

    /// A 33 × 36 matrix of the output map's shape: rows on column ranges, single entries,
    /// scattered zeros, a row whose columns are a subset of others', an empty row.
    fn sparse(rows: usize, cols: usize) -> Vec<f64> {
        let mut a = values(rows * cols, 3);
        for r in 0..rows {
            for c in 0..cols {
                let keep = match r {
                    0..=5 => c < 18 && c % 4 < 2 || c < 6,
                    6..=8 => c >= 18,
                    9..=11 => c < 24,
                    12..=23 => c == (r - 12) + 12 * ((r - 12) / 6),
                    24 => false,
                    25 => c < 6 && c != 3,
                    _ => c < 18 && (c + r) % 3 != 0,
                };
                if !keep {
                    a[r + rows * c] = 0.0;
                }
            }
        }
        a
    }

    #[test]
    fn sparse_product_equals_the_column_by_column_loop_bit_for_bit() {
        let (rows, cols) = (33, 36);
        let a = sparse(rows, cols);
        let m = SparseMatrix::of(&a, rows);
        let (y0, x) = (values(rows, 5), values(cols, 17));
        assert!(m.fits(&y0, &x) && !m.fits(&y0, &x[1..]));
        let nonzero = a.iter().filter(|v| **v != 0.0).count();
        assert!(
            m.cost() >= nonzero && m.cost() < rows * cols / 2,
            "{}",
            m.cost()
        );
        let (mut fast, mut plain, mut baseline) = (y0.clone(), y0.clone(), y0);
        m.add_matrix_vector(&mut fast, &x);
        m.add_body::<false>(&mut baseline, &x);
        column_by_column(&mut plain, &a, &x);
        assert_eq!(fast, plain);
        assert_eq!(baseline, plain, "baseline path");
        // Dense matrices: one chunk per four rows over all columns, in groups of one to
        // four chunks.
        for rows in [3, 4, 8, 11, 16, 20, 33] {
            let d = values(rows * cols, 4);
            let m = SparseMatrix::of(&d, rows);
            assert_eq!(m.cost(), rows.div_ceil(4) * 4 * cols);
            let (mut fast, mut plain, mut baseline) =
                (values(rows, 6), values(rows, 6), values(rows, 6));
            m.add_matrix_vector(&mut fast, &x);
            m.add_body::<false>(&mut baseline, &x);
            column_by_column(&mut plain, &d, &x);
            assert_eq!(fast, plain, "{rows} rows");
            assert_eq!(baseline, plain, "{rows} rows: baseline path");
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
    fn symmetric_quadratic_form_by_hand_against_the_full_form_and_without_avx() {
        // [[2, 1], [1, 3]] at (1, 2): 2 + 2·2 + 3·4 = 18.
        assert_eq!(
            symmetric_quadratic_form(&[2.0, 1.0, 1.0, 3.0], &[1.0, 2.0]),
            18.0
        );
        for n in [1, 3, 4, 5, 8, 9, 18, 23] {
            let b = values(n * n, 7);
            // A symmetric A from B + Bᵀ (exactly symmetric).
            let a: Vec<f64> = (0..n * n).map(|k| b[k] + b[(k % n) * n + k / n]).collect();
            let x = values(n, 8);
            let half = symmetric_quadratic_form(&a, &x);
            let full = double_sum(&a, &x);
            let scale: f64 = (0..n * n).map(|k| (x[k % n] * a[k] * x[k / n]).abs()).sum();
            assert!(
                (half - full).abs() <= 1e-14 * scale,
                "n = {n}: {half} {full}"
            );
            assert_eq!(
                half,
                symmetric_form_body::<false>(&a, &x),
                "n = {n}: baseline path"
            );
        }
        // Only the upper triangle is read: a different lower triangle gives the same bits.
        let (mut a, x) = (values(81, 9), values(9, 10));
        let upper = symmetric_quadratic_form(&a, &x);
        a[1] = 1e6;
        a[9 * 4 + 7] = -3e5;
        assert_eq!(symmetric_quadratic_form(&a, &x), upper);
    }

    /// The full quadratic form Σ_r Σ_c x_r a_rc x_c, term by term (the reference).
    fn double_sum(a: &[f64], x: &[f64]) -> f64 {
        let n = x.len();
        (0..n)
            .flat_map(|r| (0..n).map(move |c| (r, c)))
            .map(|(r, c)| x[r] * a[r + n * c] * x[c])
            .sum()
    }
}
