//! `idx._native`: idx's environments, episode stores and trained models for Python (the `idx`
//! package re-exports them). Arrays cross as numpy arrays; the GIL is released while Rust steps and renders.

mod models;
mod sampler;
mod store;
mod vec_env;

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// An anyhow error as a Python `ValueError` carrying the whole chain of causes.
pub(crate) fn value_error(error: anyhow::Error) -> PyErr {
    PyValueError::new_err(format!("{error:#}"))
}

/// The task names `make_vec` accepts.
#[pyfunction]
fn tasks() -> Vec<&'static str> {
    let mut names = vec!["point-mass", "kitchen"];
    names.extend(idx::envs::metaworld::tasks());
    names
}

/// Tells idx where the installed package is (its `share/` holds the assets, graphs and configs);
/// the package calls it on import. A directory without the wheel's marker (a checkout's build) is
/// ignored, so a checkout's files are used there.
#[pyfunction]
fn _set_package_dir(dir: std::path::PathBuf) {
    idx::project_files::set_package_dir(dir);
}

/// The installed package's directory, where one is in use.
#[pyfunction]
fn package_dir() -> Option<std::path::PathBuf> {
    idx::project_files::package_dir().map(std::path::Path::to_path_buf)
}

#[pymodule]
#[pyo3(name = "_native")]
fn native(module: &Bound<'_, PyModule>) -> PyResult<()> {
    module.add_function(wrap_pyfunction!(tasks, module)?)?;
    module.add_function(wrap_pyfunction!(_set_package_dir, module)?)?;
    module.add_function(wrap_pyfunction!(package_dir, module)?)?;
    module.add_function(wrap_pyfunction!(vec_env::make_vec, module)?)?;
    module.add_function(wrap_pyfunction!(vec_env::make_vec_from_config, module)?)?;
    module.add_class::<vec_env::VecEnv>()?;
    module.add_class::<store::Store>()?;
    module.add_class::<sampler::Sampler>()?;
    module.add_class::<models::Encoder>()?;
    module.add_class::<models::Policy>()?;
    module.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
