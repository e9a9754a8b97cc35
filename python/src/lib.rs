//! `cellc._native`: the Rust half of the Python package `cellc` (PyO3).
//!
//! It is a thin layer: every answer comes from the compiler's and the runtime's own
//! functions (the same as the command line's), handed to Python as JSON text (which
//! the Python half turns into dicts) or, for the environment's hot path, as raw bytes
//! that become numpy arrays without a copy per element. Long calls (compile, verify,
//! explore, optimal, simulate, parts of a sharded verification) release the GIL; a
//! single environment step (about a microsecond) does not, since releasing and
//! re-taking the GIL would cost as much as the step.

mod cell;
mod env;
mod errors;

use pyo3::prelude::*;

use cell::{_rebuild, Cell, compile, merge_parts};
use env::{Env, VecEnv};
use errors::{CompileError, UnsafeActionError};

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(compile, m)?)?;
    m.add_function(wrap_pyfunction!(_rebuild, m)?)?;
    m.add_function(wrap_pyfunction!(merge_parts, m)?)?;
    m.add_class::<Cell>()?;
    m.add_class::<Env>()?;
    m.add_class::<VecEnv>()?;
    m.add("CompileError", m.py().get_type::<CompileError>())?;
    m.add("UnsafeActionError", m.py().get_type::<UnsafeActionError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
