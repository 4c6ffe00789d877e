//! The XLA runtime: our own thin, safe binding of the PJRT C API.
//!
//! A plugin (`xla_cpu_pjrt.so`, or the CUDA plugin of `jax-cuda12-pjrt`) is loaded with libloading
//! and its C API version checked. Exported StableHLO modules are compiled once; parameters and
//! optimizer state stay on the device as buffers that each training step donates.

/// Zeroed PJRT argument struct with `struct_size` set, as the C API requires.
macro_rules! args {
    ($t:ident) => {{
        // SAFETY: PJRT argument structs are plain C structs whose all-zero value is valid.
        let mut value: $crate::runtime::ffi::$t = unsafe { std::mem::zeroed() };
        value.struct_size = std::mem::size_of::<$crate::runtime::ffi::$t>();
        value
    }};
}

mod buffer;
mod client;
mod error;
mod executable;
mod host_pages;
#[rustfmt::skip]
mod ffi;
mod plugin;
mod tensor;

pub use buffer::{Buffer, ElementType};
pub use client::{bytes_of, Client, ClientOptions, GPU_MEMORY_FRACTION};
pub use error::{Result, RuntimeError};
pub use executable::{Executable, MemoryStats};
pub use host_pages::HostPages;
pub use plugin::{Device, Plugin};
pub use tensor::TensorSpec;
