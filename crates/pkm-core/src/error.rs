//! The crate's error type: every message names the variable (or the cause) and its value.

use std::fmt;

/// An error of the PKM-Flex model or its tools.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// A parameter or input outside its valid range.
    InvalidParameter {
        /// Name of the parameter, as the user knows it.
        name: String,
        /// The offending value, printed.
        value: String,
        /// What the value must satisfy.
        reason: String,
    },
    /// A numerical procedure (root finding, eigen solution, Newton) did not succeed.
    Numerical(String),
    /// Kinematics: an unreachable or singular pose, or a forward-kinematics failure.
    Kinematics(String),
    /// The integrator failed (step size underflow, Newton divergence, ...).
    Integrator(String),
    /// Reading or writing a file.
    Io(String),
}

impl Error {
    /// A parameter error naming `name`, its `value` (numbers in [`short`] form) and the
    /// `reason` it is refused.
    pub fn parameter(
        name: impl Into<String>,
        value: impl Shown,
        reason: impl Into<String>,
    ) -> Self {
        Error::InvalidParameter {
            name: name.into(),
            value: value.shown(),
            reason: reason.into(),
        }
    }
}

/// A number as messages print it: the shortest decimal that reads back exactly for
/// magnitudes in [1e-3, 1e6) (and 0), scientific otherwise (`1e300`, never 301 digits).
pub fn short(x: f64) -> String {
    if x == 0.0 || (1e-3..1e6).contains(&x.abs()) || !x.is_finite() {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// A value in an error message ([`Error::parameter`]).
pub trait Shown {
    /// The printed value.
    fn shown(&self) -> String;
}

impl Shown for f64 {
    fn shown(&self) -> String {
        short(*self)
    }
}

impl Shown for str {
    fn shown(&self) -> String {
        self.to_string()
    }
}

impl Shown for String {
    fn shown(&self) -> String {
        self.clone()
    }
}

impl<T: Shown + ?Sized> Shown for &T {
    fn shown(&self) -> String {
        (**self).shown()
    }
}

macro_rules! shown_by_display {
    ($($t:ty),*) => {$(
        impl Shown for $t {
            fn shown(&self) -> String {
                self.to_string()
            }
        }
    )*};
}
shown_by_display!(usize, u64, u32, i32, bool);

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidParameter {
                name,
                value,
                reason,
            } => write!(f, "invalid {name} = {value}: {reason}"),
            Error::Numerical(m) => write!(f, "numerical failure: {m}"),
            Error::Kinematics(m) => write!(f, "kinematics: {m}"),
            Error::Integrator(m) => write!(f, "integrator: {m}"),
            Error::Io(m) => write!(f, "i/o: {m}"),
        }
    }
}

impl std::error::Error for Error {}

impl From<std::io::Error> for Error {
    fn from(e: std::io::Error) -> Self {
        Error::Io(e.to_string())
    }
}

/// Result with the crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

/// Checks that `value` is finite and strictly positive.
pub fn require_positive(name: &str, value: f64) -> Result<f64> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(Error::parameter(name, value, "must be finite and > 0"))
    }
}

/// Checks that `value` is finite and non-negative.
pub fn require_non_negative(name: &str, value: f64) -> Result<f64> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(Error::parameter(name, value, "must be finite and >= 0"))
    }
}

/// Checks that a count or a 1-based index is in 1..=`max`.
pub fn require_count(name: &str, value: usize, max: usize) -> Result<usize> {
    if (1..=max).contains(&value) {
        Ok(value)
    } else {
        Err(Error::parameter(
            name,
            value,
            format!("must be in 1..={max}"),
        ))
    }
}

/// Checks that `value` is at most `max` (a bound above which the model is not a machine
/// any more: its frequencies or forces would overflow); `what` says why.
pub fn require_at_most(name: &str, value: f64, max: f64, what: &str) -> Result<f64> {
    if value <= max {
        Ok(value)
    } else {
        Err(Error::parameter(
            name,
            value,
            format!("must be <= {} ({what})", short(max)),
        ))
    }
}

/// Checks a restored field (an FMU state): `values` has `len` entries, all finite. The
/// message names the field, so that a state that parses but does not fit the model is
/// refused before it is used.
pub fn require_field(field: &str, values: &[f64], len: usize) -> Result<()> {
    if values.len() != len {
        return Err(Error::parameter(
            format!("FMU state {field}"),
            format!("{} entries", values.len()),
            format!("this model has {len}"),
        ));
    }
    match values.iter().position(|v| !v.is_finite()) {
        Some(k) => Err(Error::parameter(
            format!("FMU state {field}[{k}]"),
            values[k],
            "must be finite",
        )),
        None => Ok(()),
    }
}

/// Checks that `value` is finite.
pub fn require_finite(name: &str, value: f64) -> Result<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(Error::parameter(name, value, "must be finite"))
    }
}
