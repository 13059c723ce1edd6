//! Figures published in the paper, for comparison beside our own numbers.

/// One row of Table 2: the recommended shape for one link mode and the paper's maximum
/// percentage error against its whole-machine FEA, below and above r = 10/3.
#[derive(Debug, Clone, Copy)]
pub struct Table2Row {
    /// "first out-of-plane", ...
    pub mode: &'static str,
    /// Recommended shape for r < 10/3, as `family:k`.
    pub low_shape: &'static str,
    /// Published maximum error (%) for r < 10/3.
    pub low_error_pct: f64,
    /// Recommended shape for r ≥ 10/3.
    pub high_shape: &'static str,
    /// Published maximum error (%) for r ≥ 10/3.
    pub high_error_pct: f64,
}

/// Table 2 of the paper.
pub const TABLE2: [Table2Row; 4] = [
    Table2Row {
        mode: "first out-of-plane",
        low_shape: "fixed-mass:1",
        low_error_pct: 14.9,
        high_shape: "fixed-mass:1",
        high_error_pct: 2.6,
    },
    Table2Row {
        mode: "second out-of-plane",
        low_shape: "fixed-mass:2",
        low_error_pct: 15.1,
        high_shape: "fixed-pinned:1",
        high_error_pct: 5.2,
    },
    Table2Row {
        mode: "first in-plane",
        low_shape: "pinned-pinned:1",
        low_error_pct: 11.6,
        high_shape: "pinned-pinned:1",
        high_error_pct: 9.0,
    },
    Table2Row {
        mode: "second in-plane",
        low_shape: "pinned-pinned:2",
        low_error_pct: 14.1,
        high_shape: "pinned-pinned:2",
        high_error_pct: 15.2,
    },
];

/// The paper's r-independent frequencies of the first fixed-pinned and fixed-fixed
/// shapes (Hz), obtained with E = 200 GPa (MODEL.md Sec. 4).
pub const FIXED_PINNED_1_HZ: f64 = 1170.3;
/// See [`FIXED_PINNED_1_HZ`].
pub const FIXED_FIXED_1_HZ: f64 = 1698.8;
/// Modulus that reproduces the paper's study figures.
pub const STUDY_MODULUS: f64 = 200e9;
