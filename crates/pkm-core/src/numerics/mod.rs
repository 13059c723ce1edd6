//! Small numerical building blocks shared by the models: quadrature, root finding, the
//! generalized symmetric eigenproblem, the matrix–vector kernels of the linearised
//! method and their stack buffers, and the bit-for-bit comparison of the caches that keep a result.

pub mod dense;
pub mod eigen;
pub mod quadrature;
pub mod roots;
pub mod scratch;

/// Whether a and b hold the same bits (a −0 is not a +0; a NaN equals a NaN of its bits),
/// without an early exit (the loop vectorises).
pub fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .fold(0, |differ, (p, q)| differ | (p.to_bits() ^ q.to_bits()))
            == 0
}
