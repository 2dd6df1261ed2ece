//! numpy arrays in and out.
//!
//! Inputs arrive as float64 numpy arrays (the Python wrapper converts
//! float32 and integer arrays, and rejects other dtypes). A C-contiguous,
//! aligned array is read in place, with no copy; any other layout (a
//! slice with a stride, a transposed or Fortran-ordered array) is copied
//! once into a Rust vector. Outputs are Rust vectors handed to numpy
//! without a copy (numpy frees them through Rust's allocator).
//!
//! The arrays are read while the interpreter is detached: as with every
//! numpy-consuming extension, another Python thread must not write to them
//! during the call.

use std::borrow::Cow;

use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use crate::errors::input_error;

/// An `(N, 3)` array as `N` rows, in place when the layout allows.
pub fn rows3<'a>(
    py: Python<'_>,
    name: &str,
    a: &'a PyReadonlyArray2<'_, f64>,
) -> PyResult<Cow<'a, [[f64; 3]]>> {
    let shape = a.shape();
    if shape[1] != 3 {
        return Err(input_error(
            py,
            format!(
                "{name} must have shape (N, 3), got ({}, {})",
                shape[0], shape[1]
            ),
        ));
    }
    // as_slice also accepts Fortran order, which would read x, y, z
    // columns as rows: only C order may be cast.
    if a.is_c_contiguous()
        && let Ok(flat) = a.as_slice()
        && let Ok(rows) = bytemuck::try_cast_slice::<f64, [f64; 3]>(flat)
    {
        return Ok(Cow::Borrowed(rows));
    }
    Ok(Cow::Owned(
        a.as_array()
            .rows()
            .into_iter()
            .map(|r| [r[0], r[1], r[2]])
            .collect(),
    ))
}

/// A 1-D array of `n` values (`n` the number of particles), in place when
/// contiguous.
pub fn values<'a, T: numpy::Element + Copy>(
    py: Python<'_>,
    name: &str,
    n: usize,
    a: &'a PyReadonlyArray1<'_, T>,
) -> PyResult<Cow<'a, [T]>> {
    if a.len() != n {
        return Err(input_error(
            py,
            format!(
                "{name} has {} entries, but there are {n} particles",
                a.len()
            ),
        ));
    }
    Ok(match a.as_slice() {
        Ok(s) => Cow::Borrowed(s),
        Err(_) => Cow::Owned(a.as_array().iter().copied().collect()),
    })
}

/// `N` rows as an `(N, 3)` float64 array, without a copy.
pub fn rows3_out<'py>(py: Python<'py>, v: Vec<[f64; 3]>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let n = v.len();
    let a = Array2::from_shape_vec((n, 3), v.into_flattened())
        .map_err(|e| input_error(py, format!("internal: (N, 3) output: {e}")))?;
    Ok(a.into_pyarray(py))
}

/// A vector as a 1-D array, without a copy.
pub fn values_out<T: numpy::Element>(py: Python<'_>, v: Vec<T>) -> Bound<'_, PyArray1<T>> {
    v.into_pyarray(py)
}
