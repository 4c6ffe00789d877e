//! A PJRT client on one device, and host <-> device transfers.

use super::buffer::{Buffer, ElementType};
use super::error::{Result, RuntimeError};
use super::executable::Executable;
use super::ffi;
use super::plugin::{c_str, owned_string, Device, Plugin};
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

/// What a client is created with. CPU: one device (the plugin otherwise splits the machine into
/// 4). CUDA: a BFC allocator that grows on demand up to `memory_fraction` of the GPU, instead of
/// preallocating most of it, so that a process claims only what it uses; which GPU a process sees
/// is chosen outside it, with `CUDA_VISIBLE_DEVICES` (`idx sweep` gives each worker its own).
#[derive(Clone, Debug, PartialEq)]
pub enum ClientOptions {
    Cpu,
    Cuda { memory_fraction: f32 },
}

/// The default share of a GPU's memory that one idx process may claim (`IDX_GPU_MEMORY_FRACTION`).
pub const GPU_MEMORY_FRACTION: f32 = 0.75;

impl ClientOptions {
    pub fn for_device(device: Device) -> Result<ClientOptions> {
        Ok(match device {
            Device::Cpu => ClientOptions::Cpu,
            Device::Cuda => ClientOptions::Cuda {
                memory_fraction: memory_fraction(
                    std::env::var("IDX_GPU_MEMORY_FRACTION").ok().as_deref(),
                )?,
            },
        })
    }

    /// The options as PJRT named values; the names and strings are 'static.
    fn named_values(&self) -> Vec<ffi::PJRT_NamedValue> {
        let value = |name: &'static str, kind, set: &dyn Fn(&mut ffi::PJRT_NamedValue)| {
            let (pointer, size) = c_str(name);
            let mut named = args!(PJRT_NamedValue);
            named.name = pointer;
            named.name_size = size;
            named.type_ = kind;
            named.value_size = 1;
            set(&mut named);
            named
        };
        use ffi::PJRT_NamedValue_Type::*;
        match *self {
            ClientOptions::Cpu => vec![value("cpu_device_count", PJRT_NamedValue_kInt64, &|v| {
                v.__bindgen_anon_1.int64_value = 1
            })],
            ClientOptions::Cuda { memory_fraction } => vec![
                value("allocator", PJRT_NamedValue_kString, &|v| {
                    let (text, size) = c_str("bfc");
                    v.__bindgen_anon_1.string_value = text;
                    v.value_size = size;
                }),
                value("memory_fraction", PJRT_NamedValue_kFloat, &|v| {
                    v.__bindgen_anon_1.float_value = memory_fraction
                }),
                value("preallocate", PJRT_NamedValue_kBool, &|v| {
                    v.__bindgen_anon_1.bool_value = false
                }),
            ],
        }
    }
}

/// `IDX_GPU_MEMORY_FRACTION`: a share in (0, 1], default [`GPU_MEMORY_FRACTION`].
fn memory_fraction(value: Option<&str>) -> Result<f32> {
    let Some(text) = value.filter(|v| !v.is_empty()) else {
        return Ok(GPU_MEMORY_FRACTION);
    };
    match text.parse::<f32>() {
        Ok(f) if f > 0.0 && f <= 1.0 => Ok(f),
        _ => Err(RuntimeError::Usage(format!(
            "IDX_GPU_MEMORY_FRACTION={text}: expected a share of GPU memory in (0, 1], e.g. 0.5"
        ))),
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
        let options = ClientOptions::for_device(device)?;
        let named = options.named_values();
        let mut args = args!(PJRT_Client_Create_Args);
        args.create_options = named.as_ptr();
        args.num_options = named.len();
        // The CPU plugin's start-up lines are noise; the CUDA plugin's may be the only account of
        // a failure (it can abort), so they are left alone.
        let mut create = || unsafe { (api.PJRT_Client_Create.unwrap())(&mut args) };
        let created = match device {
            Device::Cpu => quiet_stderr(create),
            Device::Cuda => create(),
        };
        plugin.check("PJRT_Client_Create", created)?;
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

    fn device_description(&self) -> Result<*mut ffi::PJRT_DeviceDescription> {
        let plugin = &self.inner.plugin;
        let mut description = args!(PJRT_Device_GetDescription_Args);
        description.device = self.inner.device;
        plugin.check("PJRT_Device_GetDescription", unsafe {
            (plugin.api().PJRT_Device_GetDescription.unwrap())(&mut description)
        })?;
        Ok(description.device_description)
    }

    /// The device's kind as the plugin reports it (the GPU's model, e.g. `NVIDIA H100 80GB HBM3`;
    /// `cpu` on the CPU plugin), part of what identifies a compiled executable.
    pub fn device_kind(&self) -> Result<String> {
        let plugin = &self.inner.plugin;
        let api = plugin.api();
        let mut kind = args!(PJRT_DeviceDescription_Kind_Args);
        kind.device_description = self.device_description()?;
        plugin.check("PJRT_DeviceDescription_Kind", unsafe {
            (api.PJRT_DeviceDescription_Kind.unwrap())(&mut kind)
        })?;
        // SAFETY: the description owns the string for the client's lifetime; it is copied here.
        Ok(unsafe { owned_string(kind.device_kind, kind.device_kind_size) })
    }

    /// The device description's attributes as `name=value`, sorted (for CUDA, e.g.
    /// `compute_capability=9.0` and `core_count=132`); empty where the plugin reports none.
    pub fn device_attributes(&self) -> Result<Vec<String>> {
        let plugin = &self.inner.plugin;
        let Some(attributes) = plugin.api().PJRT_DeviceDescription_Attributes else {
            return Ok(Vec::new());
        };
        let mut args = args!(PJRT_DeviceDescription_Attributes_Args);
        args.device_description = self.device_description()?;
        plugin.check("PJRT_DeviceDescription_Attributes", unsafe {
            attributes(&mut args)
        })?;
        // SAFETY: the description owns the attributes for the client's lifetime; copied here.
        let values = unsafe { super::plugin::named_values(args.attributes, args.num_attributes) };
        let mut text: Vec<String> = values
            .into_iter()
            .map(|(name, value)| format!("{name}={value}"))
            .collect();
        text.sort();
        Ok(text)
    }

    /// The most the device's allocator may hold, where the plugin reports a limit (a CUDA
    /// client's share of its GPU, `IDX_GPU_MEMORY_FRACTION`); None on the CPU plugin.
    pub fn memory_limit(&self) -> Option<u64> {
        let plugin = &self.inner.plugin;
        let stats = plugin.api().PJRT_Device_MemoryStats?;
        let mut args = args!(PJRT_Device_MemoryStats_Args);
        args.device = self.inner.device;
        plugin
            .check("PJRT_Device_MemoryStats", unsafe { stats(&mut args) })
            .ok()?;
        (args.bytes_limit_is_set && args.bytes_limit > 0).then_some(args.bytes_limit as u64)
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
        Ok(unsafe {
            (
                owned_string(name.platform_name, name.platform_name_size),
                owned_string(version.platform_version, version.platform_version_size),
            )
        })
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
        self.upload_with(
            data,
            element_type,
            dims,
            ffi::PJRT_HostBufferSemantics::PJRT_HostBufferSemantics_kImmutableOnlyDuringCall,
        )
    }

    /// Puts `pages` on the device. The CPU uses them in place, with no copy (the buffer keeps
    /// them), so pages never written stay free of memory on the device too; another device copies
    /// them and they are freed.
    pub fn upload_pages(
        &self,
        pages: super::HostPages,
        element_type: ElementType,
        dims: &[i64],
    ) -> Result<Buffer> {
        use ffi::PJRT_HostBufferSemantics::*;
        if self.device != Device::Cpu {
            return self.upload(pages.as_slice(), element_type, dims);
        }
        let mut buffer = self.upload_with(
            pages.as_slice(),
            element_type,
            dims,
            PJRT_HostBufferSemantics_kImmutableZeroCopy,
        )?;
        buffer.host = Some(pages);
        Ok(buffer)
    }

    /// A host buffer's upload. The event that fires when the plugin is done with the host memory
    /// is awaited here, except for a zero-copy buffer, which keeps it.
    fn upload_with(
        &self,
        data: &[u8],
        element_type: ElementType,
        dims: &[i64],
        semantics: ffi::PJRT_HostBufferSemantics,
    ) -> Result<Buffer> {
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
        args.host_buffer_semantics = semantics;
        args.device = self.inner.device;
        let call = unsafe { (plugin.api().PJRT_Client_BufferFromHostBuffer.unwrap())(&mut args) };
        plugin.check("PJRT_Client_BufferFromHostBuffer", call)?;
        let mut buffer = Buffer::from_raw(self.inner.clone(), args.buffer);
        match semantics {
            // Done with the host memory only when the buffer is destroyed: the buffer keeps it.
            ffi::PJRT_HostBufferSemantics::PJRT_HostBufferSemantics_kImmutableZeroCopy => {
                buffer.host_done = args.done_with_host_buffer
            }
            _ => plugin.await_event(args.done_with_host_buffer)?,
        }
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

/// Runs `f` with stderr captured, then writes back what it printed except the XLA plugin's
/// start-up lines (absl's "All log messages before absl::InitializeLog()" and the `I0000` info
/// line), which every command would otherwise print. Errors still come back as PJRT_Error.
fn quiet_stderr<T>(f: impl FnOnce() -> T) -> T {
    use std::io::{Read, Seek, Write};
    let Ok(mut capture) = tempfile_in_tmp() else {
        return f();
    };
    // SAFETY: dup/dup2 on the process's own stderr; restored before returning.
    let saved = unsafe { libc::dup(2) };
    if saved < 0 {
        return f();
    }
    let _ = std::io::stderr().flush();
    unsafe { libc::dup2(std::os::fd::AsRawFd::as_raw_fd(&capture), 2) };
    let result = f();
    unsafe {
        libc::dup2(saved, 2);
        libc::close(saved);
    }
    let mut text = String::new();
    if capture.rewind().is_ok() && capture.read_to_string(&mut text).is_ok() {
        let kept: String = text
            .lines()
            .filter(|line| !is_startup_noise(line))
            .map(|line| format!("{line}\n"))
            .collect();
        let _ = std::io::stderr().write_all(kept.as_bytes());
    }
    result
}

fn is_startup_noise(line: &str) -> bool {
    line.starts_with("WARNING: All log messages before absl::InitializeLog()")
        || (line.starts_with("I0000 ") && line.contains("] "))
}

/// An anonymous temporary file (unlinked at once), so nothing is left behind.
fn tempfile_in_tmp() -> std::io::Result<std::fs::File> {
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let unique = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let path = std::env::temp_dir().join(format!(".idx-stderr-{}-{unique}", std::process::id()));
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(true)
        .open(&path)?;
    std::fs::remove_file(&path)?;
    Ok(file)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gpu_memory_fraction_is_a_share() {
        assert_eq!(memory_fraction(None).unwrap(), GPU_MEMORY_FRACTION);
        assert_eq!(memory_fraction(Some("0.3")).unwrap(), 0.3);
        for bad in ["0", "1.5", "half", "-0.2"] {
            let err = memory_fraction(Some(bad)).unwrap_err().to_string();
            assert!(err.contains("IDX_GPU_MEMORY_FRACTION"), "{err}");
        }
    }

    #[test]
    fn options_name_what_each_plugin_reads() {
        let names = |options: ClientOptions| -> Vec<String> {
            options
                .named_values()
                .iter()
                .map(|v| unsafe {
                    let bytes = std::slice::from_raw_parts(v.name as *const u8, v.name_size);
                    String::from_utf8(bytes.to_vec()).unwrap()
                })
                .collect()
        };
        assert_eq!(names(ClientOptions::Cpu), ["cpu_device_count"]);
        assert_eq!(
            names(ClientOptions::Cuda {
                memory_fraction: 0.5
            }),
            ["allocator", "memory_fraction", "preallocate"]
        );
    }
}
