//! numpy arguments checked as the clients check them (float64, C-contiguous, the right shape:
//! else `TypeError` or `ValueError`, nothing converted behind the caller's back) and result
//! arrays made or reused (`out=`).

use numpy::{Element, PyArray, PyArrayDescrMethods, PyUntypedArray, PyUntypedArrayMethods, dtype};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

/// `a` as an `(n, cols)` float64 C-contiguous array (any `n` when `rows` is `None`), and `n`.
pub fn rows_in<'py>(
    name: &str,
    a: &Bound<'py, PyAny>,
    cols: usize,
    rows: Option<usize>,
) -> PyResult<(*const f64, usize)> {
    let arr = a.cast::<PyUntypedArray>().map_err(|_| {
        let t = a.get_type().name().map(|n| n.to_string()).unwrap_or_default();
        PyTypeError::new_err(format!("{name} must be a numpy array of shape (n, {cols}), got {t}"))
    })?;
    let py = a.py();
    if !has_dtype::<f64>(py, arr) {
        return Err(PyTypeError::new_err(format!(
            "{name} must have dtype float64, got {} (use {name}.astype(np.float64))",
            arr.dtype()
        )));
    }
    let shape = arr.shape();
    if arr.ndim() != 2 || shape[1] != cols {
        return Err(PyValueError::new_err(format!("{name} must have shape (n, {cols}), got {}", shape_text(shape))));
    }
    if let Some(n) = rows
        && shape[0] != n
    {
        return Err(PyValueError::new_err(format!("{name} has {} rows for {n} inputs", shape[0])));
    }
    if !arr.is_c_contiguous() {
        return Err(PyValueError::new_err(format!("{name} must be C-contiguous (use np.ascontiguousarray({name}))")));
    }
    if !arr.is_aligned() {
        return Err(PyValueError::new_err(format!("{name} is not aligned to 8 bytes (use {name}.copy())")));
    }
    let a = arr.cast::<PyArray<f64, numpy::IxDyn>>()?;
    Ok((numpy::PyArrayMethods::data(a) as *const f64, shape[0]))
}

/// Whether `a`'s elements are `T`s. NumPy's built-in descriptors are singletons, so an array
/// made with `T`'s dtype holds that very descriptor: one pointer comparison, and numpy's
/// equivalence test for the rest (a byte-swapped or other-spelled equivalent type).
fn has_dtype<T: Element>(py: Python<'_>, a: &Bound<'_, PyUntypedArray>) -> bool {
    let want = dtype::<T>(py);
    // SAFETY: `a` is a live array (borrowed); its `descr` field is a pointer numpy keeps set.
    #[allow(unsafe_code)]
    let descr = unsafe { (*a.as_array_ptr()).fields.descr };
    std::ptr::eq(descr.cast(), want.as_ptr()) || a.dtype().is_equiv_to(&want)
}

/// A numpy shape as Python prints it.
fn shape_text(shape: &[usize]) -> String {
    match shape {
        [one] => format!("({one},)"),
        _ => format!("({})", shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")),
    }
}

/// A result array of `shape`: a new one, or `reuse` after checking that it has that shape and
/// type, is C-contiguous and writable. Returns it and its first element.
pub fn result<'py, T: Element>(
    py: Python<'py>,
    what: &str,
    shape: &[usize],
    reuse: Option<&Bound<'py, PyAny>>,
) -> PyResult<(Bound<'py, PyAny>, *mut u8)> {
    let Some(given) = reuse else {
        // SAFETY (of `new`): the kernels write every value of every output (a test in
        // tlpm_core::ops checks it), so no uninitialised element is ever read.
        #[allow(unsafe_code)]
        let a = unsafe { PyArray::<T, numpy::IxDyn>::new(py, shape, false) };
        let ptr = numpy::PyArrayMethods::data(&a) as *mut u8;
        return Ok((a.into_any(), ptr));
    };
    let arr = given
        .cast::<PyUntypedArray>()
        .map_err(|_| PyTypeError::new_err(format!("out: {what} must be a numpy array")))?;
    if !has_dtype::<T>(py, arr) {
        return Err(PyTypeError::new_err(format!(
            "out: {what} must have dtype {}, got {}",
            dtype::<T>(py),
            arr.dtype()
        )));
    }
    if arr.shape() != shape {
        return Err(PyValueError::new_err(format!(
            "out: {what} must have shape {}, got {}",
            shape_text(shape),
            shape_text(arr.shape())
        )));
    }
    if !arr.is_c_contiguous() || !arr.is_aligned() || !writeable(arr) {
        return Err(PyValueError::new_err(format!("out: {what} must be C-contiguous, aligned and writable")));
    }
    let a = arr.cast::<PyArray<T, numpy::IxDyn>>()?;
    Ok((given.clone(), numpy::PyArrayMethods::data(a) as *mut u8))
}

/// Whether numpy lets the array be written.
fn writeable(a: &Bound<'_, PyUntypedArray>) -> bool {
    // SAFETY: the array object is alive (borrowed) and its `flags` field is plain data.
    #[allow(unsafe_code)]
    let flags = unsafe { (*a.as_array_ptr()).fields.flags };
    flags & numpy::npyffi::NPY_ARRAY_WRITEABLE != 0
}
