//! The errors `cellc._native` raises, and answers as JSON text.

use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;

pyo3::create_exception!(
    _native,
    CompileError,
    PyException,
    "A cell that does not compile."
);
pyo3::create_exception!(
    _native,
    UnsafeActionError,
    PyValueError,
    "An action the shield does not allow in the current state."
);

pub(crate) fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

pub(crate) fn json<T: serde::Serialize>(x: &T) -> PyResult<String> {
    serde_json::to_string(x).map_err(|e| value_error(format!("internal error: {e}")))
}
