//! `idx.Encoder` and `idx.Policy`: an idx-trained encoder or finetuned policy from its run
//! directory, run through idx's own PJRT runtime (no JAX), on any batch of numpy observations.

use crate::value_error;
use idx::runtime::Device;
use idx::trained::{Input, Runtime};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};

fn locked<T>(inner: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic inside a call leaves nothing half-changed: the models are read-only.
    inner
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn runtime(device: &str, artifacts: Option<PathBuf>) -> PyResult<Runtime> {
    let device = match device {
        "cpu" => Device::Cpu,
        "cuda" => Device::Cuda,
        other => {
            return Err(PyValueError::new_err(format!(
                "device must be \"cpu\" or \"cuda\", got {other:?}"
            )))
        }
    };
    Runtime::open(artifacts.as_deref(), device).map_err(value_error)
}

/// A numpy array checked against `dtype` and the per-observation shape `item`: (N, *item) or a
/// single observation (*item). Returns its bytes (C order), N, and whether it was a single one.
fn observations(
    array: &Bound<'_, PyAny>,
    what: &str,
    dtype: &str,
    item: &[usize],
) -> PyResult<(Vec<u8>, usize, bool)> {
    let untyped = array
        .cast::<PyUntypedArray>()
        .map_err(|_| PyTypeError::new_err(format!("{what} must be a numpy array of {dtype}")))?;
    let shape = untyped.shape().to_vec();
    let got = untyped.dtype().str()?.to_string();
    let expected = format!(
        "(N, {})",
        item.iter()
            .map(|d| d.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    let single = shape == item;
    if !single && (shape.len() != item.len() + 1 || shape[1..] != *item || shape[0] == 0) {
        return Err(PyValueError::new_err(format!(
            "{what} must have shape {expected} or a single observation's {item:?}, got {shape:?}"
        )));
    }
    let n = if single { 1 } else { shape[0] };
    let wrong = || PyTypeError::new_err(format!("{what} must be {dtype} {expected}, got {got}"));
    let bytes = match dtype {
        "uint8" => in_logical_order::<u8>(array).ok_or_else(wrong)?,
        _ => idx::runtime::bytes_of(&in_logical_order::<f32>(array).ok_or_else(wrong)?).to_vec(),
    };
    Ok((bytes, n, single))
}

/// The array's values in logical (C) order whatever its memory order or strides, if its dtype is
/// `T`.
fn in_logical_order<T: numpy::Element + Copy>(array: &Bound<'_, PyAny>) -> Option<Vec<T>> {
    let typed = array.cast::<numpy::PyArrayDyn<T>>().ok()?;
    Some(typed.readonly().as_array().iter().copied().collect())
}

/// A frozen encoder from a pretraining stage's directory (`<run>/pretrain/id-n1`).
#[pyclass(module = "idx")]
pub struct Encoder {
    /// Behind a lock: device buffers may move between threads but not be shared by them, and
    /// calls release the GIL.
    inner: Mutex<idx::trained::Encoder>,
    /// What never changes, read without the lock (which a running call holds).
    image_size: usize,
    features: usize,
    dir: PathBuf,
}

#[pymethods]
impl Encoder {
    #[new]
    #[pyo3(signature = (stage_dir, *, device = "cpu", artifacts = None))]
    fn new(stage_dir: PathBuf, device: &str, artifacts: Option<PathBuf>) -> PyResult<Encoder> {
        let runtime = runtime(device, artifacts)?;
        let inner = idx::trained::Encoder::open(&runtime, &stage_dir).map_err(value_error)?;
        Ok(Encoder {
            image_size: inner.image_size,
            features: inner.features,
            dir: inner.dir.clone(),
            inner: Mutex::new(inner),
        })
    }

    /// The square frames' size the encoder takes.
    #[getter]
    fn image_size(&self) -> usize {
        self.image_size
    }

    /// Features per frame.
    #[getter]
    fn features(&self) -> usize {
        self.features
    }

    /// Features (N, features) float32 of pixels (N, H, W, 3) uint8, or (features,) of one frame.
    fn encode<'py>(
        &self,
        py: Python<'py>,
        pixels: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (size, width) = (self.image_size(), self.features());
        let (bytes, n, single) = observations(pixels, "pixels", "uint8", &[size, size, 3])?;
        let features = py
            .detach(|| locked(&self.inner).encode(&bytes))
            .map_err(value_error)?;
        shaped(py, features, n, width, single)
    }

    fn __repr__(&self) -> String {
        format!(
            "idx.Encoder({}: {}px -> {} features)",
            self.dir.display(),
            self.image_size,
            self.features
        )
    }
}

fn shaped<'py>(
    py: Python<'py>,
    values: Vec<f32>,
    n: usize,
    width: usize,
    single: bool,
) -> PyResult<Bound<'py, PyAny>> {
    if single {
        return Ok(PyArray1::from_vec(py, values).into_any());
    }
    let array = numpy::ndarray::Array2::from_shape_vec((n, width), values)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(PyArray2::from_owned_array(py, array).into_any())
}

/// A finetuned policy from its directory (`<run>/finetune/<representation>/seed-<i>`), with the
/// run's encoder (or the stage directory `encoder`).
#[pyclass(module = "idx")]
pub struct Policy {
    inner: Mutex<idx::trained::Policy>,
    representation: &'static str,
    action_dim: usize,
    /// The observations' dtype and per-observation shape.
    dtype: &'static str,
    item: Vec<usize>,
}

#[pymethods]
impl Policy {
    #[new]
    #[pyo3(signature = (finetune_dir, *, encoder = None, device = "cpu", artifacts = None))]
    fn new(
        finetune_dir: PathBuf,
        encoder: Option<PathBuf>,
        device: &str,
        artifacts: Option<PathBuf>,
    ) -> PyResult<Policy> {
        let runtime = runtime(device, artifacts)?;
        let inner = idx::trained::Policy::open(&runtime, &finetune_dir, encoder.as_deref())
            .map_err(value_error)?;
        let (dtype, item) = match &inner.input {
            Input::Encoded(encoder) => ("uint8", vec![encoder.image_size, encoder.image_size, 3]),
            Input::Pixels { image_size } => ("uint8", vec![*image_size, *image_size, 3]),
            Input::States { state_dim } => ("float32", vec![*state_dim]),
        };
        Ok(Policy {
            representation: inner.representation.name(),
            action_dim: inner.action_dim,
            dtype,
            item,
            inner: Mutex::new(inner),
        })
    }

    /// The representation the policy reads (`id`, `pixels_aug`, `states`, ...).
    #[getter]
    fn representation(&self) -> &'static str {
        self.representation
    }

    #[getter]
    fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// Actions (N, action_dim) float32 in [-1, 1] for observations: pixels (N, H, W, 3) uint8, or
    /// states (N, state_dim) float32 for a States policy; a single observation gives (action_dim,).
    fn act<'py>(&self, py: Python<'py>, obs: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let (bytes, n, single) = observations(obs, "obs", self.dtype, &self.item)?;
        let actions = py
            .detach(|| locked(&self.inner).act(&bytes, n))
            .map_err(value_error)?;
        shaped(py, actions, n, self.action_dim(), single)
    }

    fn __repr__(&self) -> String {
        format!(
            "idx.Policy({}: {} actions)",
            self.representation(),
            self.action_dim()
        )
    }
}
