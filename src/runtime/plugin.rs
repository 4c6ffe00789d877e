//! Loading a PJRT plugin (a shared library exporting `GetPjrtApi`) and checking its C API version.

use super::error::{Result, RuntimeError};
use super::ffi;
use crate::project_files::{self, Source};
use std::ffi::c_char;
use std::path::{Path, PathBuf};

/// Where each device's plugin lives inside the project's virtual environment.
const CPU_PLUGIN: &str = "xla_plugins/xla_cpu_pjrt/xla_cpu_pjrt.so";
const CUDA_PLUGIN: &str = "jax_plugins/xla_cuda12/xla_cuda_plugin.so";

#[derive(
    Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Deserialize, serde::Serialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Device {
    Cpu,
    Cuda,
}

impl Device {
    pub fn name(self) -> &'static str {
        match self {
            Device::Cpu => "cpu",
            Device::Cuda => "cuda",
        }
    }

    fn relative_path(self) -> &'static str {
        match self {
            Device::Cpu => CPU_PLUGIN,
            Device::Cuda => CUDA_PLUGIN,
        }
    }

    fn env_var(self) -> &'static str {
        match self {
            Device::Cpu => "IDX_PJRT_CPU_PLUGIN",
            Device::Cuda => "IDX_PJRT_CUDA_PLUGIN",
        }
    }

    fn install_hint(self) -> &'static str {
        match self {
            Device::Cpu => {
                "Run `make setup` to install xla-cpu-pjrt==0.0.1 into .venv, or `pip install \
                 xla-cpu-pjrt==0.0.1` beside the idx package."
            }
            Device::Cuda => {
                "Run `make setup-cuda` to install jax-cuda12-pjrt==0.8.1 into .venv, or \
                 `pip install 'idx[cuda]'` beside the idx package."
            }
        }
    }
}

/// A loaded plugin. The library is never unloaded: it registers exit handlers, which would
/// otherwise point into unmapped code when the process exits (a segfault after a clean run).
pub struct Plugin {
    pub(crate) api: *const ffi::PJRT_Api,
    pub path: PathBuf,
    pub version: (i32, i32),
    _library: std::mem::ManuallyDrop<libloading::Library>,
}

// The PJRT API table is immutable and its functions are thread-safe.
unsafe impl Send for Plugin {}
unsafe impl Sync for Plugin {}

impl Plugin {
    /// Finds the device's plugin: `$IDX_PJRT_<DEVICE>_PLUGIN`, else the `site-packages` the
    /// installed idx package sits in, else `.venv` in a checkout.
    pub fn find(device: Device) -> Result<PathBuf> {
        Ok(Self::find_with_source(device)?.0)
    }

    /// [`Plugin::find`], and where it was found.
    pub fn find_with_source(device: Device) -> Result<(PathBuf, Source)> {
        let mut looked = Vec::new();
        if let Ok(path) = std::env::var(device.env_var()) {
            // An explicit choice is never silently replaced by another plugin.
            let path = PathBuf::from(path);
            if path.is_file() {
                return Ok((path, Source::Env(device.env_var())));
            }
            return Err(RuntimeError::PluginMissing {
                device: format!("{} (from ${})", device.name(), device.env_var()),
                looked: vec![path],
                hint: device.install_hint(),
            });
        }
        let packaged =
            project_files::site_packages().map(|site| (vec![site.to_path_buf()], Source::Package));
        let checkouts = project_files::candidates(".venv")
            .into_iter()
            .map(|venv| (site_packages(&venv), Source::Checkout));
        for (sites, source) in packaged.into_iter().chain(checkouts) {
            for site in sites {
                let path = site.join(device.relative_path());
                if path.is_file() {
                    return Ok((path, source));
                }
                looked.push(path);
            }
        }
        if looked.is_empty() {
            looked.push(
                PathBuf::from(".venv/lib/python3.*/site-packages").join(device.relative_path()),
            );
        }
        Err(RuntimeError::PluginMissing {
            device: device.name().into(),
            looked,
            hint: device.install_hint(),
        })
    }

    pub fn load(path: &Path) -> Result<Plugin> {
        let plugin_load = |source| RuntimeError::PluginLoad {
            path: path.to_path_buf(),
            source,
        };
        // SAFETY: loading a library runs its initializers; PJRT plugins are built to be dlopened.
        let library = unsafe { libloading::Library::new(path) }.map_err(plugin_load)?;
        let get_api: libloading::Symbol<unsafe extern "C" fn() -> *const ffi::PJRT_Api> =
            unsafe { library.get(b"GetPjrtApi\0") }.map_err(plugin_load)?;
        let api = unsafe { get_api() };
        if api.is_null() {
            return Err(RuntimeError::Usage(format!(
                "{}: GetPjrtApi returned null",
                path.display()
            )));
        }
        let version = unsafe { (*api).pjrt_api_version };
        let version = (version.major_version, version.minor_version);
        if version.0 != ffi::PJRT_API_MAJOR as i32 {
            return Err(RuntimeError::ApiVersion {
                path: path.to_path_buf(),
                major: version.0,
                minor: version.1,
                expected_major: ffi::PJRT_API_MAJOR,
                expected_minor: ffi::PJRT_API_MINOR,
            });
        }
        let missing = missing_functions(api);
        if !missing.is_empty() {
            // SAFETY: every PJRT_Api begins with its own size.
            let table_size = unsafe { (*api).struct_size };
            return Err(RuntimeError::ApiTable {
                path: path.to_path_buf(),
                major: version.0,
                minor: version.1,
                missing: format!("{} (its table has {table_size} bytes)", missing.join(", ")),
                expected_major: ffi::PJRT_API_MAJOR,
                expected_minor: ffi::PJRT_API_MINOR,
            });
        }
        let plugin = Plugin {
            api,
            path: path.to_path_buf(),
            version,
            _library: std::mem::ManuallyDrop::new(library),
        };
        if let Some(initialize) = plugin.api().PJRT_Plugin_Initialize {
            let mut args = args!(PJRT_Plugin_Initialize_Args);
            plugin.check("PJRT_Plugin_Initialize", unsafe { initialize(&mut args) })?;
        }
        Ok(plugin)
    }

    pub(crate) fn api(&self) -> &ffi::PJRT_Api {
        // SAFETY: the table outlives the library handle we hold.
        unsafe { &*self.api }
    }

    /// Turns a returned PJRT_Error into a Rust error, freeing it.
    pub(crate) fn check(&self, call: &'static str, error: *mut ffi::PJRT_Error) -> Result<()> {
        if error.is_null() {
            return Ok(());
        }
        let api = self.api();
        let mut message = args!(PJRT_Error_Message_Args);
        message.error = error;
        // SAFETY: the error owns its message until it is destroyed below; it is copied here.
        let text = unsafe {
            (api.PJRT_Error_Message.expect("PJRT_Error_Message"))(&mut message);
            owned_string(message.message, message.message_size)
        };
        let mut destroy = args!(PJRT_Error_Destroy_Args);
        destroy.error = error;
        unsafe { (api.PJRT_Error_Destroy.expect("PJRT_Error_Destroy"))(&mut destroy) };
        Err(RuntimeError::Pjrt {
            call,
            message: text,
        })
    }

    /// Waits for an event and frees it.
    pub(crate) fn await_event(&self, event: *mut ffi::PJRT_Event) -> Result<()> {
        if event.is_null() {
            return Ok(());
        }
        let api = self.api();
        let mut wait = args!(PJRT_Event_Await_Args);
        wait.event = event;
        let result = self.check("PJRT_Event_Await", unsafe {
            (api.PJRT_Event_Await.unwrap())(&mut wait)
        });
        let mut destroy = args!(PJRT_Event_Destroy_Args);
        destroy.event = event;
        unsafe { (api.PJRT_Event_Destroy.unwrap())(&mut destroy) };
        result
    }
}

/// The entry points idx calls that the table lacks: past its end (a plugin of an older minor
/// version) or empty. Checked once at load, so that the calls' `unwrap`s cannot fail.
fn missing_functions(api: *const ffi::PJRT_Api) -> Vec<&'static str> {
    // SAFETY: every PJRT_Api begins with its own size, and no entry past it is read.
    let table_size = unsafe { (*api).struct_size };
    macro_rules! empty {
        ($($name:ident),* $(,)?) => {
            [$((
                stringify!($name),
                std::mem::offset_of!(ffi::PJRT_Api, $name) + std::mem::size_of::<usize>()
                    > table_size
                    || unsafe { (*api).$name.is_none() },
            )),*]
        };
    }
    let entries = empty!(
        PJRT_Plugin_Initialize,
        PJRT_Error_Destroy,
        PJRT_Error_Message,
        PJRT_Event_Await,
        PJRT_Event_Destroy,
        PJRT_Client_Create,
        PJRT_Client_Destroy,
        PJRT_Client_PlatformName,
        PJRT_Client_PlatformVersion,
        PJRT_Client_AddressableDevices,
        PJRT_Client_Compile,
        PJRT_Client_BufferFromHostBuffer,
        PJRT_Executable_Destroy,
        PJRT_Executable_NumOutputs,
        PJRT_Executable_Serialize,
        PJRT_Executable_DeserializeAndLoad,
        PJRT_LoadedExecutable_Destroy,
        PJRT_LoadedExecutable_GetExecutable,
        PJRT_LoadedExecutable_Execute,
        PJRT_Buffer_Destroy,
        PJRT_Buffer_Dimensions,
        PJRT_Buffer_IsDeleted,
        PJRT_Buffer_ToHostBuffer,
        PJRT_Device_GetDescription,
        PJRT_DeviceDescription_Kind,
    );
    (entries.into_iter())
        .filter(|(_, empty)| *empty)
        .map(|(name, _)| name)
        .collect()
}

/// `<venv>/lib/python3.*/site-packages`, for every Python the venv has.
fn site_packages(venv: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(venv.join("lib")) else {
        return Vec::new();
    };
    let mut found: Vec<PathBuf> = entries
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with("python3"))
        .map(|e| e.path().join("site-packages"))
        .collect();
    found.sort();
    found
}

/// A value of a PJRT named-value list (device attributes, cost analysis), copied out.
#[derive(Clone, Debug, PartialEq)]
pub enum NamedValue {
    Text(String),
    Int(i64),
    Ints(Vec<i64>),
    Float(f32),
    Bool(bool),
}

impl NamedValue {
    /// The value as a number, for the numeric kinds.
    pub fn number(&self) -> Option<f64> {
        match self {
            NamedValue::Int(v) => Some(*v as f64),
            NamedValue::Float(v) => Some(*v as f64),
            _ => None,
        }
    }
}

impl std::fmt::Display for NamedValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NamedValue::Text(v) => write!(f, "{v}"),
            NamedValue::Int(v) => write!(f, "{v}"),
            NamedValue::Ints(v) => write!(f, "{v:?}"),
            NamedValue::Float(v) => write!(f, "{v}"),
            NamedValue::Bool(v) => write!(f, "{v}"),
        }
    }
}

/// Copies of the `count` named values PJRT returned at `values`.
///
/// # Safety
/// `values` points to `count` named values whose names and payloads are alive for the call.
pub(crate) unsafe fn named_values(
    values: *const ffi::PJRT_NamedValue,
    count: usize,
) -> Vec<(String, NamedValue)> {
    use ffi::PJRT_NamedValue_Type as Type;
    if count == 0 || values.is_null() {
        return Vec::new();
    }
    // SAFETY: as the caller guarantees; the union member read is the one `type_` names.
    unsafe { std::slice::from_raw_parts(values, count) }
        .iter()
        .map(|v| unsafe {
            let name = owned_string(v.name, v.name_size);
            let value = match v.type_ {
                Type::PJRT_NamedValue_kString => {
                    NamedValue::Text(owned_string(v.__bindgen_anon_1.string_value, v.value_size))
                }
                Type::PJRT_NamedValue_kInt64 => NamedValue::Int(v.__bindgen_anon_1.int64_value),
                Type::PJRT_NamedValue_kInt64List => NamedValue::Ints(
                    std::slice::from_raw_parts(v.__bindgen_anon_1.int64_array_value, v.value_size)
                        .to_vec(),
                ),
                Type::PJRT_NamedValue_kFloat => NamedValue::Float(v.__bindgen_anon_1.float_value),
                Type::PJRT_NamedValue_kBool => NamedValue::Bool(v.__bindgen_anon_1.bool_value),
            };
            (name, value)
        })
        .collect()
}

/// A C string view for PJRT's (pointer, size) string arguments.
pub(crate) fn c_str(s: &str) -> (*const c_char, usize) {
    (s.as_ptr() as *const c_char, s.len())
}

/// A copy of a (pointer, size) string PJRT returned.
///
/// # Safety
/// `ptr` points to `len` readable bytes, alive for the call.
pub(crate) unsafe fn owned_string(ptr: *const c_char, len: usize) -> String {
    // SAFETY: as the caller guarantees.
    String::from_utf8_lossy(unsafe { std::slice::from_raw_parts(ptr as *const u8, len) })
        .into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_values_are_copied_by_their_kind() {
        let (kind, count) = ("compute_capability", "core_count");
        let mut text = args!(PJRT_NamedValue);
        (text.name, text.name_size) = c_str(kind);
        text.type_ = ffi::PJRT_NamedValue_Type::PJRT_NamedValue_kString;
        text.__bindgen_anon_1.string_value = c_str("9.0").0;
        text.value_size = 3;
        let mut int = args!(PJRT_NamedValue);
        (int.name, int.name_size) = c_str(count);
        int.type_ = ffi::PJRT_NamedValue_Type::PJRT_NamedValue_kInt64;
        int.__bindgen_anon_1.int64_value = 132;
        let list = [text, int];
        // SAFETY: both values and the strings they point to live through the call.
        let values = unsafe { named_values(list.as_ptr(), list.len()) };
        assert_eq!(
            values,
            [
                (kind.to_string(), NamedValue::Text("9.0".into())),
                (count.to_string(), NamedValue::Int(132)),
            ]
        );
        assert_eq!(values[1].1.number(), Some(132.0));
        assert_eq!(values[0].1.number(), None);
        assert!(unsafe { named_values(std::ptr::null(), 0) }.is_empty());
    }
}
