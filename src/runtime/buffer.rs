//! Device buffers.

use super::client::ClientInner;
use super::error::{Result, RuntimeError};
use super::ffi;
use std::sync::Arc;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ElementType {
    F32,
    S32,
    U32,
    U8,
}

impl ElementType {
    /// The numpy dtype name, as the manifest writes it.
    pub fn from_dtype(dtype: &str) -> Result<ElementType> {
        match dtype {
            "float32" => Ok(ElementType::F32),
            "int32" => Ok(ElementType::S32),
            "uint32" => Ok(ElementType::U32),
            "uint8" => Ok(ElementType::U8),
            other => Err(RuntimeError::Usage(format!(
                "unsupported dtype {other:?} in the manifest"
            ))),
        }
    }

    pub fn size(self) -> usize {
        match self {
            ElementType::U8 => 1,
            _ => 4,
        }
    }

    pub(crate) fn to_pjrt(self) -> ffi::PJRT_Buffer_Type {
        use ffi::PJRT_Buffer_Type::*;
        match self {
            ElementType::F32 => PJRT_Buffer_Type_F32,
            ElementType::S32 => PJRT_Buffer_Type_S32,
            ElementType::U32 => PJRT_Buffer_Type_U32,
            ElementType::U8 => PJRT_Buffer_Type_U8,
        }
    }
}

/// An array on the device. Dropping it frees the device memory.
pub struct Buffer {
    client: Arc<ClientInner>,
    pub(crate) raw: *mut ffi::PJRT_Buffer,
    /// Host memory the device uses in place (a CPU buffer made by `Client::upload_pages`), and
    /// the event that says the device is done with it: awaited after the buffer is destroyed,
    /// before the memory is freed with the fields.
    pub(crate) host: Option<super::HostPages>,
    pub(crate) host_done: *mut ffi::PJRT_Event,
}

unsafe impl Send for Buffer {}

impl Buffer {
    pub(crate) fn from_raw(client: Arc<ClientInner>, raw: *mut ffi::PJRT_Buffer) -> Buffer {
        Buffer {
            client,
            raw,
            host: None,
            host_done: std::ptr::null_mut(),
        }
    }

    pub fn dims(&self) -> Result<Vec<i64>> {
        let plugin = &self.client.plugin;
        let mut args = args!(PJRT_Buffer_Dimensions_Args);
        args.buffer = self.raw;
        plugin.check("PJRT_Buffer_Dimensions", unsafe {
            (plugin.api().PJRT_Buffer_Dimensions.unwrap())(&mut args)
        })?;
        Ok(unsafe { std::slice::from_raw_parts(args.dims, args.num_dims) }.to_vec())
    }

    /// Whether the buffer's memory was given away, e.g. donated to a program's output.
    pub fn is_deleted(&self) -> bool {
        let plugin = &self.client.plugin;
        let mut args = args!(PJRT_Buffer_IsDeleted_Args);
        args.buffer = self.raw;
        let call = unsafe { (plugin.api().PJRT_Buffer_IsDeleted.unwrap())(&mut args) };
        plugin.check("PJRT_Buffer_IsDeleted", call).is_ok() && args.is_deleted
    }

    /// The size in bytes of the buffer's host copy.
    pub fn host_size(&self) -> Result<usize> {
        let plugin = &self.client.plugin;
        let mut args = args!(PJRT_Buffer_ToHostBuffer_Args);
        args.src = self.raw;
        plugin.check("PJRT_Buffer_ToHostBuffer", unsafe {
            (plugin.api().PJRT_Buffer_ToHostBuffer.unwrap())(&mut args)
        })?;
        Ok(args.dst_size)
    }

    /// Copies the buffer to `out`, which must have exactly the buffer's byte size.
    pub fn copy_to_host(&self, out: &mut [u8]) -> Result<()> {
        let plugin = &self.client.plugin;
        let mut args = args!(PJRT_Buffer_ToHostBuffer_Args);
        args.src = self.raw;
        args.dst = out.as_mut_ptr() as *mut _;
        args.dst_size = out.len();
        plugin.check("PJRT_Buffer_ToHostBuffer", unsafe {
            (plugin.api().PJRT_Buffer_ToHostBuffer.unwrap())(&mut args)
        })?;
        plugin.await_event(args.event)
    }

    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let mut out = vec![0u8; self.host_size()?];
        self.copy_to_host(&mut out)?;
        Ok(out)
    }

    pub fn to_f32(&self) -> Result<Vec<f32>> {
        let mut out = vec![0f32; self.host_size()? / 4];
        // SAFETY: f32 has no invalid bit patterns.
        let bytes =
            unsafe { std::slice::from_raw_parts_mut(out.as_mut_ptr() as *mut u8, out.len() * 4) };
        self.copy_to_host(bytes)?;
        Ok(out)
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        let mut args = args!(PJRT_Buffer_Destroy_Args);
        args.buffer = self.raw;
        unsafe { (self.client.plugin.api().PJRT_Buffer_Destroy.unwrap())(&mut args) };
        // An error here leaves nothing to free; the pages outlive it either way.
        let _ = self.client.plugin.await_event(self.host_done);
    }
}
