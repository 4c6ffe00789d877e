//! Compiled programs and their execution, with donated and borrowed inputs.

use super::buffer::Buffer;
use super::client::{Client, ClientInner};
use super::error::{Result, RuntimeError};
use super::ffi;
use super::plugin::c_str;
use std::sync::Arc;

/// A serialized `xla.CompileOptionsProto` with one replica and one partition:
/// field 3 (executable_build_options) = { field 4 (num_replicas) = 1, field 5 (num_partitions) = 1 }.
/// Used where the exporter wrote no options of jax's own for the device.
const DEFAULT_COMPILE_OPTIONS: &[u8] = &[0x1a, 0x04, 0x20, 0x01, 0x28, 0x01];

/// Device bytes of a compiled program, by XLA's buffer assignment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MemoryStats {
    pub arguments: u64,
    pub outputs: u64,
    /// Outputs written into donated arguments' buffers.
    pub aliased: u64,
    pub temporaries: u64,
    pub code: u64,
}

impl MemoryStats {
    /// The bytes live while the program runs: its arguments, the outputs that do not reuse a
    /// donated argument's buffer, its temporaries and its code.
    pub fn while_running(&self) -> u64 {
        self.arguments + self.outputs.saturating_sub(self.aliased) + self.temporaries + self.code
    }
}

pub struct Executable {
    client: Arc<ClientInner>,
    raw: *mut ffi::PJRT_LoadedExecutable,
    pub name: String,
    pub num_outputs: usize,
}

unsafe impl Send for Executable {}
unsafe impl Sync for Executable {}

impl Executable {
    pub(crate) fn compile(
        client: &Client,
        module: &[u8],
        name: &str,
        options: Option<&[u8]>,
    ) -> Result<Executable> {
        let inner = &client.inner;
        let api = inner.plugin.api();
        let (format, format_size) = c_str("mlir");
        let mut program = args!(PJRT_Program);
        program.code = module.as_ptr() as *mut _;
        program.code_size = module.len();
        program.format = format;
        program.format_size = format_size;
        let mut args = args!(PJRT_Client_Compile_Args);
        args.client = inner.raw;
        args.program = &program;
        let options = options.unwrap_or(DEFAULT_COMPILE_OPTIONS);
        args.compile_options = options.as_ptr() as *const _;
        args.compile_options_size = options.len();
        let call = unsafe { (api.PJRT_Client_Compile.unwrap())(&mut args) };
        inner
            .plugin
            .check("PJRT_Client_Compile", call)
            .map_err(|e| match e {
                RuntimeError::Pjrt { call, message } => RuntimeError::Pjrt {
                    call,
                    message: format!("{name}: {message}"),
                },
                other => other,
            })?;
        Executable::loaded(client, args.executable, name)
    }

    /// Loads an executable that [`Executable::serialize`] wrote, for the same plugin and device.
    pub(crate) fn deserialize(client: &Client, bytes: &[u8], name: &str) -> Result<Executable> {
        let inner = &client.inner;
        let api = inner.plugin.api();
        let mut args = args!(PJRT_Executable_DeserializeAndLoad_Args);
        args.client = inner.raw;
        args.serialized_executable = bytes.as_ptr() as *const _;
        args.serialized_executable_size = bytes.len();
        let call = unsafe { (api.PJRT_Executable_DeserializeAndLoad.unwrap())(&mut args) };
        inner
            .plugin
            .check("PJRT_Executable_DeserializeAndLoad", call)?;
        Executable::loaded(client, args.loaded_executable, name)
    }

    /// Takes ownership of a loaded executable that the plugin returned, and reads its output count.
    fn loaded(
        client: &Client,
        raw: *mut ffi::PJRT_LoadedExecutable,
        name: &str,
    ) -> Result<Executable> {
        let mut executable = Executable {
            client: client.inner.clone(),
            raw,
            name: name.to_string(),
            num_outputs: 0,
        };
        executable.num_outputs = executable.query_num_outputs()?;
        Ok(executable)
    }

    /// The compiled program as bytes that [`Executable::deserialize`] loads again, skipping the
    /// compiler (the persistent compile cache).
    pub fn serialize(&self) -> Result<Vec<u8>> {
        self.with_executable(|plugin, executable| {
            let api = plugin.api();
            let mut args = args!(PJRT_Executable_Serialize_Args);
            args.executable = executable;
            let call = unsafe { (api.PJRT_Executable_Serialize.unwrap())(&mut args) };
            plugin.check("PJRT_Executable_Serialize", call)?;
            let bytes = unsafe {
                std::slice::from_raw_parts(
                    args.serialized_bytes as *const u8,
                    args.serialized_bytes_size,
                )
            }
            .to_vec();
            if let Some(deleter) = args.serialized_executable_deleter {
                unsafe { deleter(args.serialized_executable) };
            }
            Ok(bytes)
        })
    }

    /// Calls `f` with the unloaded executable behind this loaded one, freeing it afterwards.
    fn with_executable<T>(
        &self,
        f: impl FnOnce(&super::plugin::Plugin, *mut ffi::PJRT_Executable) -> Result<T>,
    ) -> Result<T> {
        let plugin = &self.client.plugin;
        let api = plugin.api();
        let mut get = args!(PJRT_LoadedExecutable_GetExecutable_Args);
        get.loaded_executable = self.raw;
        let call = unsafe { (api.PJRT_LoadedExecutable_GetExecutable.unwrap())(&mut get) };
        plugin.check("PJRT_LoadedExecutable_GetExecutable", call)?;
        let result = f(plugin, get.executable);
        let mut destroy = args!(PJRT_Executable_Destroy_Args);
        destroy.executable = get.executable;
        unsafe { (api.PJRT_Executable_Destroy.unwrap())(&mut destroy) };
        result
    }

    /// XLA's cost analysis of the compiled program: its properties ("flops", "bytes accessed",
    /// ...) with numeric values. `None` where the plugin does not offer the entry point.
    pub fn cost_analysis(&self) -> Result<Option<Vec<(String, f64)>>> {
        let Some(analyse) = self.client.plugin.api().PJRT_Executable_GetCostAnalysis else {
            return Ok(None);
        };
        self.with_executable(|plugin, executable| {
            let mut args = args!(PJRT_Executable_GetCostAnalysis_Args);
            args.executable = executable;
            let call = unsafe { analyse(&mut args) };
            plugin.check("PJRT_Executable_GetCostAnalysis", call)?;
            // SAFETY: the executable owns the properties until it is destroyed, after `f` returns.
            let properties =
                unsafe { super::plugin::named_values(args.properties, args.num_properties) };
            let numeric = properties
                .into_iter()
                .filter_map(|(name, value)| Some((name, value.number()?)));
            Ok(Some(numeric.collect()))
        })
    }

    /// XLA's buffer assignment of the compiled program on its device. `None` where the plugin does
    /// not offer the entry point.
    pub fn memory_stats(&self) -> Result<Option<MemoryStats>> {
        let Some(stats) = self
            .client
            .plugin
            .api()
            .PJRT_Executable_GetCompiledMemoryStats
        else {
            return Ok(None);
        };
        self.with_executable(|plugin, executable| {
            let mut args = args!(PJRT_Executable_GetCompiledMemoryStats_Args);
            args.executable = executable;
            let call = unsafe { stats(&mut args) };
            plugin.check("PJRT_Executable_GetCompiledMemoryStats", call)?;
            let bytes = |b: i64| b.max(0) as u64;
            Ok(Some(MemoryStats {
                arguments: bytes(args.argument_size_in_bytes),
                outputs: bytes(args.output_size_in_bytes),
                aliased: bytes(args.alias_size_in_bytes),
                temporaries: bytes(args.temp_size_in_bytes),
                code: bytes(args.generated_code_size_in_bytes),
            }))
        })
    }

    fn query_num_outputs(&self) -> Result<usize> {
        self.with_executable(|plugin, executable| {
            let mut outputs = args!(PJRT_Executable_NumOutputs_Args);
            outputs.executable = executable;
            let call = unsafe { (plugin.api().PJRT_Executable_NumOutputs.unwrap())(&mut outputs) };
            plugin.check("PJRT_Executable_NumOutputs", call)?;
            Ok(outputs.num_outputs)
        })
    }

    /// Runs the program on `donated` inputs followed by `borrowed` ones. The donated buffers are
    /// consumed (their memory may be reused for outputs); borrowed buffers are left intact.
    pub fn execute(&self, donated: Vec<Buffer>, borrowed: &[&Buffer]) -> Result<Vec<Buffer>> {
        Ok(self.execute_counting_donations(donated, borrowed)?.0)
    }

    /// As [`Executable::execute`], also returning how many donated buffers XLA actually took over
    /// (aliased to an output), which shows whether donation reached the compiled program.
    pub fn execute_counting_donations(
        &self,
        donated: Vec<Buffer>,
        borrowed: &[&Buffer],
    ) -> Result<(Vec<Buffer>, usize)> {
        let plugin = &self.client.plugin;
        let api = plugin.api();
        let inputs: Vec<*mut ffi::PJRT_Buffer> = donated
            .iter()
            .map(|b| b.raw)
            .chain(borrowed.iter().map(|b| b.raw))
            .collect();
        // Marking borrowed inputs non-donatable keeps them alive even if the module aliases them.
        let keep: Vec<i64> = (donated.len()..inputs.len()).map(|i| i as i64).collect();
        let mut options = args!(PJRT_ExecuteOptions);
        options.non_donatable_input_indices = keep.as_ptr();
        options.num_non_donatable_input_indices = keep.len();
        let mut outputs: Vec<*mut ffi::PJRT_Buffer> = vec![std::ptr::null_mut(); self.num_outputs];
        let argument_list = inputs.as_ptr();
        let output_list = outputs.as_mut_ptr();
        let mut complete: *mut ffi::PJRT_Event = std::ptr::null_mut();
        let mut args = args!(PJRT_LoadedExecutable_Execute_Args);
        args.executable = self.raw;
        args.options = &mut options;
        args.argument_lists = &argument_list;
        args.num_devices = 1;
        args.num_args = inputs.len();
        args.output_lists = &output_list;
        args.device_complete_events = &mut complete;
        let call = unsafe { (api.PJRT_LoadedExecutable_Execute.unwrap())(&mut args) };
        plugin
            .check("PJRT_LoadedExecutable_Execute", call)
            .map_err(|e| match e {
                RuntimeError::Pjrt { call, message } => RuntimeError::Pjrt {
                    call,
                    message: format!("{}: {message}", self.name),
                },
                other => other,
            })?;
        let results = outputs
            .into_iter()
            .map(|raw| Buffer::from_raw(self.client.clone(), raw))
            .collect();
        plugin.await_event(complete)?;
        let consumed = donated.iter().filter(|b| b.is_deleted()).count();
        drop(donated);
        Ok((results, consumed))
    }
}

impl Drop for Executable {
    fn drop(&mut self) {
        let mut args = args!(PJRT_LoadedExecutable_Destroy_Args);
        args.executable = self.raw;
        unsafe {
            (self
                .client
                .plugin
                .api()
                .PJRT_LoadedExecutable_Destroy
                .unwrap())(&mut args)
        };
    }
}
