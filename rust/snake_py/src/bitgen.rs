//! The bridge to numpy's bit generators: scenarios drawn in Rust from a numpy `BitGenerator`, under its lock.

use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use pyo3::types::{PyCapsule, PyCapsuleMethods};
use snake_core::scenarios::{self, RawDraws};
use std::ffi::c_void;

use crate::convert::{drawn_tuple, family_from, DrawnTuple};
use crate::errors::invalid;

/// numpy's C interface to a bit generator (`bitgen_t` of numpy/random/bitgen.h), the pointer in
/// `BitGenerator.capsule`. The function pointers may be null in a bit generator that never
/// filled them in: `NumpyDraws::new` checks the two it calls.
#[repr(C)]
struct NumpyBitGen {
    state: *mut c_void,
    next_uint64: Option<unsafe extern "C" fn(*mut c_void) -> u64>,
    next_uint32: Option<unsafe extern "C" fn(*mut c_void) -> u32>,
    next_double: Option<unsafe extern "C" fn(*mut c_void) -> f64>,
    next_raw: Option<unsafe extern "C" fn(*mut c_void) -> u64>,
}

/// Raw draws from a numpy bit generator, through its C functions.
struct NumpyDraws {
    state: *mut c_void,
    next_uint32: unsafe extern "C" fn(*mut c_void) -> u32,
    next_double: unsafe extern "C" fn(*mut c_void) -> f64,
}

impl NumpyDraws {
    fn new(bitgen: &NumpyBitGen) -> Option<Self> {
        Some(Self { state: bitgen.state, next_uint32: bitgen.next_uint32?, next_double: bitgen.next_double? })
    }
}

impl RawDraws for NumpyDraws {
    fn next_double(&mut self) -> f64 {
        // SAFETY: numpy's own function on its own state; the caller holds the GIL and keeps the
        // bit generator alive (see `sample_scenario`).
        unsafe { (self.next_double)(self.state) }
    }
    fn next_u32(&mut self) -> u32 {
        // SAFETY: as in next_double.
        unsafe { (self.next_uint32)(self.state) }
    }
}

/// Draw a scenario of `family` (with the parameters `kwargs`) with numpy's `bit_generator`,
/// holding its lock as numpy's own draws do, as a drawn tuple (see `DrawnTuple`).
#[pyfunction]
#[pyo3(signature = (family, bit_generator, kwargs = None))]
pub(crate) fn sample_scenario(
    family: &str,
    bit_generator: &Bound<'_, PyAny>,
    kwargs: Option<&Bound<'_, PyDict>>,
) -> PyResult<DrawnTuple> {
    let family = family_from(family, kwargs)?;
    let py = bit_generator.py();
    let not_a_bit_generator =
        || invalid("bit_generator", bit_generator, "a numpy BitGenerator (Generator.bit_generator)");
    let capsule = bit_generator
        .getattr(intern!(py, "capsule"))
        .ok()
        .and_then(|c| c.cast_into::<PyCapsule>().ok())
        .ok_or_else(not_a_bit_generator)?;
    let lock = bit_generator.getattr(intern!(py, "lock")).map_err(|_| not_a_bit_generator())?;
    let bitgen = capsule.pointer_checked(Some(c"BitGenerator"))?;
    // SAFETY: a capsule named "BitGenerator" holds numpy's bitgen_t, valid while the bit
    // generator lives: `bit_generator` is borrowed for this call, which runs no Python code
    // while it draws.
    let bitgen = unsafe { &*bitgen.as_ptr().cast::<NumpyBitGen>() };
    let mut draws = NumpyDraws::new(bitgen)
        .ok_or_else(|| invalid("bit_generator", bit_generator, "a bit generator with its C functions set"))?;
    // Another thread may be drawing from it with the GIL released (numpy's bulk draws do), under
    // the lock; `acquire` waits for it with the GIL released.
    let held = HeldLock::acquire(lock)?;
    let drawn = scenarios::sample(family, &mut draws);
    held.release()?;
    Ok(drawn_tuple(&drawn))
}

/// A Python lock held until `release`, or until dropped (if a panic unwinds past it).
struct HeldLock<'py>(Option<Bound<'py, PyAny>>);

impl<'py> HeldLock<'py> {
    fn acquire(lock: Bound<'py, PyAny>) -> PyResult<Self> {
        lock.call_method0(intern!(lock.py(), "acquire"))?;
        Ok(Self(Some(lock)))
    }

    fn release(mut self) -> PyResult<()> {
        let lock = self.0.take().expect("held until released");
        lock.call_method0(intern!(lock.py(), "release")).map(drop)
    }
}

impl Drop for HeldLock<'_> {
    fn drop(&mut self) {
        if let Some(lock) = self.0.take() {
            // Unwinding already: a failure to release can only be reported as unraisable.
            if let Err(e) = lock.call_method0(intern!(lock.py(), "release")) {
                e.write_unraisable(lock.py(), Some(&lock));
            }
        }
    }
}
