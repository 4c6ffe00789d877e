//! A PJRT client on one device, and host <-> device transfers.

use super::buffer::{Buffer, ElementType};
use super::error::{Result, RuntimeError};
use super::executable::Executable;
use super::ffi;
use super::plugin::{c_str, Device, Plugin};
use std::sync::Arc;

pub(crate) struct ClientInner {
    pub(crate) plugin: Plugin,
    pub(crate) raw: *mut ffi::PJRT_Client,
    pub(crate) device: *mut ffi::PJRT_Device,
}

// PJRT clients are thread-safe; the raw handles are only used through the C API.
unsafe impl Send for ClientInner {}
unsafe impl Sync for ClientInner {}

impl Drop for ClientInner {
    fn drop(&mut self) {
        let mut args = args!(PJRT_Client_Destroy_Args);
        args.client = self.raw;
        unsafe { (self.plugin.api().PJRT_Client_Destroy.unwrap())(&mut args) };
    }
}

/// A client bound to the first addressable device of a plugin.
#[derive(Clone)]
pub struct Client {
    pub(crate) inner: Arc<ClientInner>,
    pub device: Device,
}

impl Client {
    /// Finds, loads and starts the plugin for `device`.
    pub fn open(device: Device) -> Result<Client> {
        let plugin = Plugin::load(&Plugin::find(device)?)?;
        Client::with_plugin(plugin, device)
    }

    pub fn with_plugin(plugin: Plugin, device: Device) -> Result<Client> {
        let api = plugin.api();
        // One CPU device: the CPU plugin otherwise splits the machine into 4 devices.
        let option_name = "cpu_device_count";
        let (name, name_size) = c_str(option_name);
        let mut option = args!(PJRT_NamedValue);
        option.name = name;
        option.name_size = name_size;
        option.type_ = ffi::PJRT_NamedValue_Type::PJRT_NamedValue_kInt64;
        option.__bindgen_anon_1.int64_value = 1;
        option.value_size = 1;
        let mut args = args!(PJRT_Client_Create_Args);
        if device == Device::Cpu {
            args.create_options = &option;
            args.num_options = 1;
        }
        plugin.check("PJRT_Client_Create", unsafe {
            (api.PJRT_Client_Create.unwrap())(&mut args)
        })?;
        let raw = args.client;

        let mut devices = args!(PJRT_Client_AddressableDevices_Args);
        devices.client = raw;
        let inner_device = {
            let call = unsafe { (api.PJRT_Client_AddressableDevices.unwrap())(&mut devices) };
            plugin.check("PJRT_Client_AddressableDevices", call)?;
            if devices.num_addressable_devices == 0 {
                return Err(RuntimeError::Usage(format!(
                    "{}: no addressable device",
                    plugin.path.display()
                )));
            }
            unsafe { *devices.addressable_devices }
        };
        Ok(Client {
            inner: Arc::new(ClientInner {
                plugin,
                raw,
                device: inner_device,
            }),
            device,
        })
    }

    pub fn plugin(&self) -> &Plugin {
        &self.inner.plugin
    }

    /// The platform's name and version as the plugin reports them (e.g. `cpu`, `<unknown>`), part
    /// of what identifies a compiled executable.
    pub fn platform(&self) -> Result<(String, String)> {
        let plugin = &self.inner.plugin;
        let api = plugin.api();
        let mut name = args!(PJRT_Client_PlatformName_Args);
        name.client = self.inner.raw;
        plugin.check("PJRT_Client_PlatformName", unsafe {
            (api.PJRT_Client_PlatformName.unwrap())(&mut name)
        })?;
        let mut version = args!(PJRT_Client_PlatformVersion_Args);
        version.client = self.inner.raw;
        plugin.check("PJRT_Client_PlatformVersion", unsafe {
            (api.PJRT_Client_PlatformVersion.unwrap())(&mut version)
        })?;
        // SAFETY: the client owns both strings for its lifetime; they are copied here.
        let text = |ptr: *const std::ffi::c_char, len: usize| unsafe {
            String::from_utf8_lossy(std::slice::from_raw_parts(ptr as *const u8, len)).into_owned()
        };
        Ok((
            text(name.platform_name, name.platform_name_size),
            text(version.platform_version, version.platform_version_size),
        ))
    }

    /// Loads an executable serialized by [`Executable::serialize`] on this plugin and device.
    pub fn deserialize(&self, bytes: &[u8], name: &str) -> Result<Executable> {
        Executable::deserialize(self, bytes, name)
    }

    /// Compiles a serialized StableHLO module (MLIR bytecode or text) with a serialized
    /// `xla.CompileOptionsProto`, or one replica and one partition when `options` is None.
    pub fn compile(&self, module: &[u8], name: &str, options: Option<&[u8]>) -> Result<Executable> {
        Executable::compile(self, module, name, options)
    }

    /// Copies a host array to the device. `data` holds `dims` elements of `element_type`.
    pub fn upload(&self, data: &[u8], element_type: ElementType, dims: &[i64]) -> Result<Buffer> {
        let expected = dims.iter().product::<i64>() as usize * element_type.size();
        if data.len() != expected {
            return Err(RuntimeError::Usage(format!(
                "upload: {} bytes for dims {dims:?} of {element_type:?}, expected {expected}",
                data.len()
            )));
        }
        let plugin = &self.inner.plugin;
        let mut args = args!(PJRT_Client_BufferFromHostBuffer_Args);
        args.client = self.inner.raw;
        args.data = data.as_ptr() as *const _;
        args.type_ = element_type.to_pjrt();
        args.dims = dims.as_ptr();
        args.num_dims = dims.len();
        args.host_buffer_semantics =
            ffi::PJRT_HostBufferSemantics::PJRT_HostBufferSemantics_kImmutableOnlyDuringCall;
        args.device = self.inner.device;
        let call = unsafe { (plugin.api().PJRT_Client_BufferFromHostBuffer.unwrap())(&mut args) };
        plugin.check("PJRT_Client_BufferFromHostBuffer", call)?;
        let buffer = Buffer::from_raw(self.inner.clone(), args.buffer);
        plugin.await_event(args.done_with_host_buffer)?;
        Ok(buffer)
    }

    pub fn upload_f32(&self, data: &[f32], dims: &[i64]) -> Result<Buffer> {
        self.upload(bytes_of(data), ElementType::F32, dims)
    }

    pub fn upload_u32(&self, data: &[u32], dims: &[i64]) -> Result<Buffer> {
        self.upload(bytes_of(data), ElementType::U32, dims)
    }
}

/// The bytes of a slice of plain numbers.
pub fn bytes_of<T: Copy>(data: &[T]) -> &[u8] {
    // SAFETY: f32/u32/i32/u8 have no padding and every byte pattern is a valid u8.
    unsafe { std::slice::from_raw_parts(data.as_ptr() as *const u8, std::mem::size_of_val(data)) }
}
