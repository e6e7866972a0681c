//! Mapping of [`trav_core::TravError`] onto Python exceptions.
//!
//! Shape and parameter errors become `ValueError`; numerical failures
//! `ArithmeticError`; a buffer that cannot be allocated (an input too large
//! for the memory available) `MemoryError`, naming the buffer and its size.
//! Dtype problems are caught before the core is called and raised as
//! `TypeError` (see `arrays.rs`).

use pyo3::exceptions::{PyArithmeticError, PyMemoryError, PyValueError};
use pyo3::PyErr;
use trav_core::TravError;

/// Converts a core error into the Python exception users should catch.
pub fn to_py(e: TravError) -> PyErr {
    match e {
        TravError::Numerical { .. } => PyArithmeticError::new_err(e.to_string()),
        TravError::OutOfMemory { .. } => PyMemoryError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// `Result` extension: `.py()?` turns a core error into a `PyErr`.
pub trait IntoPyResult<T> {
    fn py(self) -> pyo3::PyResult<T>;
}

impl<T> IntoPyResult<T> for Result<T, TravError> {
    fn py(self) -> pyo3::PyResult<T> {
        self.map_err(to_py)
    }
}

/// A Python integer argument that must be a count (`usize`): a negative
/// value is a `ValueError` naming `name` and what was `expected`.
pub fn count_arg(name: &'static str, value: i64, expected: impl Into<String>) -> pyo3::PyResult<usize> {
    usize::try_from(value).map_err(|_| to_py(TravError::param(name, expected, value)))
}

/// `msg` about the argument `to` instead of `from`: its leading `"from:"`
/// becomes `"to:"` (a message that does not start so gets `"to: "` first).
/// For core errors raised under a kernel's own argument name.
pub fn renamed_message(msg: &str, from: &str, to: &str) -> String {
    match msg.strip_prefix(from).and_then(|rest| rest.strip_prefix(':')) {
        Some(rest) => format!("{to}:{rest}"),
        None => format!("{to}: {msg}"),
    }
}
