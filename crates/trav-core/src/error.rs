//! The one error type of the crate.
//!
//! Each variant carries the name of the argument at fault and a sentence of
//! what was expected, so that the message reads
//! `"n_segments: expected an integer in [1, 307200], got 0"`.

use std::fmt;

/// Result alias used throughout trav-core.
pub type Result<T> = std::result::Result<T, TravError>;

/// Everything that can go wrong in a trav-core kernel.
#[derive(Debug, Clone, PartialEq)]
pub enum TravError {
    /// A scalar parameter is outside its valid range (Python: `ValueError`).
    InvalidParameter {
        name: &'static str,
        expected: String,
        got: String,
    },
    /// An array has the wrong shape or size (Python: `ValueError`).
    InvalidShape {
        name: &'static str,
        expected: String,
        got: String,
    },
    /// An input holds values the computation cannot use, such as NaN
    /// (Python: `ValueError`).
    InvalidData { name: &'static str, reason: String },
    /// A numerical procedure could not produce a finite answer
    /// (Python: `ArithmeticError`).
    Numerical { what: String },
    /// A working or output buffer could not be allocated: the input is too
    /// large for the memory available (Python: `MemoryError`). `what` names
    /// the buffer, `bytes` is its size (`usize::MAX` when it does not even
    /// fit the address space). See [`crate::fallible`].
    OutOfMemory { what: &'static str, bytes: usize },
}

impl TravError {
    /// Shorthand for [`TravError::InvalidParameter`].
    pub fn param(name: &'static str, expected: impl Into<String>, got: impl fmt::Display) -> Self {
        TravError::InvalidParameter {
            name,
            expected: expected.into(),
            got: got.to_string(),
        }
    }

    /// Shorthand for [`TravError::InvalidShape`].
    pub fn shape(name: &'static str, expected: impl Into<String>, got: impl fmt::Display) -> Self {
        TravError::InvalidShape {
            name,
            expected: expected.into(),
            got: got.to_string(),
        }
    }

    /// Shorthand for [`TravError::InvalidData`].
    pub fn data(name: &'static str, reason: impl Into<String>) -> Self {
        TravError::InvalidData {
            name,
            reason: reason.into(),
        }
    }
}

impl fmt::Display for TravError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TravError::InvalidParameter { name, expected, got }
            | TravError::InvalidShape { name, expected, got } => {
                write!(f, "{name}: expected {expected}, got {got}")
            }
            TravError::InvalidData { name, reason } => write!(f, "{name}: {reason}"),
            TravError::Numerical { what } => write!(f, "numerical failure: {what}"),
            TravError::OutOfMemory { what, bytes } if *bytes > isize::MAX as usize => {
                write!(f, "{what}: out of memory: could not allocate more than {} bytes (the address space)", isize::MAX)
            }
            TravError::OutOfMemory { what, bytes } => {
                write!(f, "{what}: out of memory: could not allocate {bytes} bytes ({})", Binary(*bytes))
            }
        }
    }
}

impl std::error::Error for TravError {}

/// A byte count in binary units, one decimal: `1.5 KiB`, `3.0 GiB`.
struct Binary(usize);

impl fmt::Display for Binary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        const UNITS: [&str; 7] = ["bytes", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
        let mut v = self.0 as f64;
        let mut unit = 0;
        while v >= 1024.0 && unit + 1 < UNITS.len() {
            v /= 1024.0;
            unit += 1;
        }
        if unit == 0 {
            write!(f, "{} bytes", self.0)
        } else {
            write!(f, "{v:.1} {}", UNITS[unit])
        }
    }
}

/// Most iterations an iterative kernel accepts (SLIC, EM, the reference's
/// k-means): each converges in tens, and a mistyped `10**9` would otherwise
/// run for hours.
pub const MAX_ITERATIONS: usize = 10_000;

/// Checks an iteration count: at least `min`, at most [`MAX_ITERATIONS`].
pub fn require_iterations(name: &'static str, value: usize, min: usize) -> Result<()> {
    if (min..=MAX_ITERATIONS).contains(&value) {
        Ok(())
    } else {
        Err(TravError::param(name, format!("an integer in [{min}, {MAX_ITERATIONS}]"), value))
    }
}

/// Checks that a floating-point parameter is finite and strictly positive.
pub fn require_positive(name: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(TravError::param(name, "a finite number > 0", value))
    }
}

/// Checks that a floating-point parameter is finite and not negative.
pub fn require_non_negative(name: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(TravError::param(name, "a finite number >= 0", value))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn message_names_argument_and_expectation() {
        let e = TravError::param("n_segments", "an integer in [1, 100]", 0);
        assert_eq!(e.to_string(), "n_segments: expected an integer in [1, 100], got 0");
    }

    #[test]
    fn positivity_checks() {
        assert!(require_positive("k", 1.0).is_ok());
        assert!(require_positive("k", 0.0).is_err());
        assert!(require_positive("k", f64::NAN).is_err());
        assert!(require_positive("k", f64::INFINITY).is_err());
        assert!(require_non_negative("s", 0.0).is_ok());
        assert!(require_non_negative("s", -1e-9).is_err());
    }
}
