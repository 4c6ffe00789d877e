//! The EGL contexts headless rendering draws in, spread over more than one EGL display.
//!
//! Mesa's llvmpipe rasterizes every context of one display in that display's one pool of
//! rasterizer threads, so two workers rendering on one display queue behind each other (measured
//! on pick-place at 320x240 with `LP_NUM_THREADS=1`: 2 threads on one display drew 1.65x one
//! thread's frames, on two displays 2.05x). Mesa offers two displays with the same
//! software rasterizer: the device platform's software device and the surfaceless platform. Each
//! worker thread takes the next of them in turn, and the second is used only when its GL renderer
//! is the first's, so a frame does not depend on which display drew it.
//!
//! On Mesa's software rasterizers the contexts of one display draw one at a time: llvmpipe
//! crashed (in swrast_dri, inside `mjr_render`) when several threads drew on one display at once,
//! or one uploaded textures while another drew, as a pool of 8 kitchen environments did. Threads
//! on different displays still draw at once, and a GPU's driver is not held back.

use anyhow::{anyhow, bail, Context, Result};
use libloading::Library;
use std::ffi::{c_char, c_void, CStr};
use std::ptr::null_mut;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, MutexGuard, OnceLock, PoisonError};

type Handle = *mut c_void;

const LIBRARY: &str = "libEGL.so.1";
/// The Debian packages headless rendering needs (the Makefile's APT_PACKAGES include them).
const PACKAGES: &str = "libegl1 libegl-mesa0 libgl1-mesa-dri libglvnd0 libgl1";
const PLATFORM_DEVICE: u32 = 0x313F;
const PLATFORM_SURFACELESS: u32 = 0x31DD;
const OPENGL_API: u32 = 0x30A2;
const NONE: i32 = 0x3038;
const GL_RENDERER: u32 = 0x1F01;
/// EGL_CUDA_DEVICE_NV, of EGL_NV_device_cuda.
const CUDA_DEVICE_NV: i32 = 0x323A;
/// RGB 8 bits each, depth 24, stencil 8, pbuffer surfaces, desktop OpenGL (MuJoCo's offscreen
/// buffer is its own framebuffer object; the surface only has to exist).
const CONFIG: [i32; 15] = [
    0x3024, 8, // red
    0x3023, 8, // green
    0x3022, 8, // blue
    0x3025, 24, // depth
    0x3026, 8, // stencil
    0x3033, 0x0001, // surface type: pbuffer
    0x3040, 0x0008, // renderable type: OpenGL
    NONE,
];

/// The entry points idx calls, loaded from the system's libEGL (glvnd dispatches to Mesa).
struct Api {
    get_proc_address: unsafe extern "C" fn(*const c_char) -> *mut c_void,
    get_platform_display: unsafe extern "C" fn(u32, Handle, *const isize) -> Handle,
    initialize: unsafe extern "C" fn(Handle, *mut i32, *mut i32) -> u32,
    choose_config: unsafe extern "C" fn(Handle, *const i32, *mut Handle, i32, *mut i32) -> u32,
    bind_api: unsafe extern "C" fn(u32) -> u32,
    create_context: unsafe extern "C" fn(Handle, Handle, Handle, *const i32) -> Handle,
    create_pbuffer_surface: unsafe extern "C" fn(Handle, Handle, *const i32) -> Handle,
    make_current: unsafe extern "C" fn(Handle, Handle, Handle, Handle) -> u32,
    get_current_context: unsafe extern "C" fn() -> Handle,
    destroy_context: unsafe extern "C" fn(Handle, Handle) -> u32,
    destroy_surface: unsafe extern "C" fn(Handle, Handle) -> u32,
    get_error: unsafe extern "C" fn() -> i32,
    /// Kept loaded for the process's life: the pointers above point into it.
    _library: Library,
}

// SAFETY: the entry points are plain C functions that EGL makes callable from any thread.
unsafe impl Send for Api {}
unsafe impl Sync for Api {}

impl Api {
    fn load() -> Result<Api> {
        // SAFETY: libEGL's initializers have no preconditions.
        let library =
            unsafe { Library::new(LIBRARY) }.with_context(|| format!("loading {LIBRARY}"))?;
        // SAFETY: each symbol is declared with its signature from the EGL 1.5 headers.
        unsafe {
            Ok(Api {
                get_proc_address: *library.get(b"eglGetProcAddress\0")?,
                get_platform_display: *library.get(b"eglGetPlatformDisplay\0")?,
                initialize: *library.get(b"eglInitialize\0")?,
                choose_config: *library.get(b"eglChooseConfig\0")?,
                bind_api: *library.get(b"eglBindAPI\0")?,
                create_context: *library.get(b"eglCreateContext\0")?,
                create_pbuffer_surface: *library.get(b"eglCreatePbufferSurface\0")?,
                make_current: *library.get(b"eglMakeCurrent\0")?,
                get_current_context: *library.get(b"eglGetCurrentContext\0")?,
                destroy_context: *library.get(b"eglDestroyContext\0")?,
                destroy_surface: *library.get(b"eglDestroySurface\0")?,
                get_error: *library.get(b"eglGetError\0")?,
                _library: library,
            })
        }
    }

    fn error(&self, call: &str) -> anyhow::Error {
        // SAFETY: eglGetError only reads this thread's error state.
        anyhow!("{call} failed (EGL error {:#x})", unsafe {
            (self.get_error)()
        })
    }

    /// The devices of EGL_EXT_device_enumeration, in EGL's order.
    fn devices(&self) -> Vec<Handle> {
        type QueryDevices = unsafe extern "C" fn(i32, *mut Handle, *mut i32) -> u32;
        // SAFETY: a NUL-terminated name; a non-null result is eglQueryDevicesEXT.
        let query = unsafe { (self.get_proc_address)(c"eglQueryDevicesEXT".as_ptr()) };
        if query.is_null() {
            return Vec::new();
        }
        // SAFETY: the pointer is eglQueryDevicesEXT, whose signature QueryDevices is.
        let query: QueryDevices = unsafe { std::mem::transmute(query) };
        let mut devices = [null_mut(); 16];
        let mut count = 0;
        // SAFETY: the buffer holds the 16 devices asked for.
        if unsafe { query(16, devices.as_mut_ptr(), &mut count) } == 0 {
            return Vec::new();
        }
        devices[..count.max(0) as usize].to_vec()
    }

    /// The CUDA device number of an EGL device (EGL_NV_device_cuda), where the driver has one.
    /// It counts the GPUs this process may use, as CUDA does under `CUDA_VISIBLE_DEVICES`.
    fn cuda_ordinal(&self, device: Handle) -> Option<isize> {
        type QueryAttrib = unsafe extern "C" fn(Handle, i32, *mut isize) -> u32;
        // SAFETY: a NUL-terminated name; a non-null result is eglQueryDeviceAttribEXT.
        let query = unsafe { (self.get_proc_address)(c"eglQueryDeviceAttribEXT".as_ptr()) };
        if query.is_null() {
            return None;
        }
        // SAFETY: the pointer is eglQueryDeviceAttribEXT, whose signature QueryAttrib is.
        let query: QueryAttrib = unsafe { std::mem::transmute(query) };
        let mut value = 0;
        // SAFETY: a device EGL listed and room for one attribute value.
        (unsafe { query(device, CUDA_DEVICE_NV, &mut value) } != 0).then_some(value)
    }

    /// The CUDA number of each of `devices`.
    fn cuda_ordinals(&self, devices: &[Handle]) -> Vec<Option<isize>> {
        devices.iter().map(|&d| self.cuda_ordinal(d)).collect()
    }

    /// An initialized display of `platform`, and the GL renderer a context on it reports.
    fn display(&'static self, platform: u32, native: Handle) -> Result<Display> {
        // SAFETY: a platform enum with its native display (a device, or none) and no attributes.
        let handle = unsafe { (self.get_platform_display)(platform, native, std::ptr::null()) };
        let (mut major, mut minor) = (0, 0);
        // SAFETY: initializing a display EGL returned.
        if handle.is_null() || unsafe { (self.initialize)(handle, &mut major, &mut minor) } == 0 {
            return Err(self.error("eglInitialize"));
        }
        let probe = GlContext::on(self, handle, 1, 1)?;
        probe.make_current()?;
        type GetString = unsafe extern "C" fn(u32) -> *const c_char;
        // SAFETY: a NUL-terminated name; glGetString has the signature GetString.
        let get_string = unsafe { (self.get_proc_address)(c"glGetString".as_ptr()) };
        if get_string.is_null() {
            bail!("EGL has no glGetString");
        }
        // SAFETY: a context is current; glGetString returns a static NUL-terminated string.
        let renderer = unsafe {
            let get_string: GetString = std::mem::transmute(get_string);
            let name = get_string(GL_RENDERER);
            if name.is_null() {
                bail!("glGetString(GL_RENDERER) returned nothing");
            }
            CStr::from_ptr(name).to_string_lossy().into_owned()
        };
        let software = ["llvmpipe", "softpipe", "swrast"]
            .iter()
            .any(|name| renderer.contains(name));
        Ok(Display {
            handle: handle as usize,
            renderer,
            busy: software.then(|| Mutex::new(())),
        })
    }
}

/// An initialized EGL display (its handle as an address, shareable across threads).
struct Display {
    handle: usize,
    renderer: String,
    /// On a software rasterizer: held by the one thread making, drawing with or freeing GL
    /// objects on this display.
    busy: Option<Mutex<()>>,
}

fn api() -> Result<&'static Api> {
    static API: OnceLock<std::result::Result<Api, String>> = OnceLock::new();
    API.get_or_init(|| Api::load().map_err(|e| format!("{e:#}")))
        .as_ref()
        .map_err(|e| anyhow!("{e}"))
}

/// The first device that makes a context, trying first the GPU that is this process's CUDA
/// device 0 (see `device_order`), then the surfaceless display if it renders with the same GL
/// renderer.
fn open() -> Result<Vec<Display>> {
    let api = api()?;
    let mut errors = Vec::new();
    let mut first = None;
    let devices = api.devices();
    let ordinals = api.cuda_ordinals(&devices);
    let chosen = std::env::var(DEVICE_OVERRIDE).ok();
    let order = device_order(&ordinals, chosen.as_deref())?;
    if chosen.is_none()
        && order.first().is_some_and(|&i| ordinals[i] != Some(0))
        && ordinals.iter().any(Option::is_some)
    {
        eprintln!(
            "warning: no EGL device is this process's CUDA device 0; rendering on EGL device {} \
             (set {DEVICE_OVERRIDE}=N to choose)",
            order[0]
        );
    }
    for device in order.into_iter().map(|i| devices[i]) {
        match api.display(PLATFORM_DEVICE, device) {
            Ok(display) => {
                first = Some(display);
                break;
            }
            Err(e) => errors.push(format!("{e:#}")),
        }
    }
    let surfaceless = api.display(PLATFORM_SURFACELESS, null_mut());
    let displays = match (first, surfaceless) {
        (Some(first), Ok(second)) if second.renderer == first.renderer => vec![first, second],
        (Some(first), _) => vec![first],
        (None, Ok(second)) => vec![second],
        (None, Err(e)) => {
            errors.push(format!("{e:#}"));
            bail!("no EGL display made a context: {}", errors.join("; "))
        }
    };
    Ok(displays)
}

/// Names the EGL device (its index in EGL's enumeration) to render on, instead of the GPU that
/// matches the process's CUDA device.
pub const DEVICE_OVERRIDE: &str = "IDX_EGL_DEVICE";

/// The indices of EGL's devices, given their CUDA numbers, in the order to try them: the one the
/// user named in `IDX_EGL_DEVICE` alone; else first the one that is CUDA device 0, the GPU that
/// `CUDA_VISIBLE_DEVICES` gives this process and XLA computes on, then the rest in EGL's order.
/// EGL itself ignores `CUDA_VISIBLE_DEVICES`, so without this every `idx sweep --device cuda`
/// worker would render on the node's first GPU.
pub fn device_order(ordinals: &[Option<isize>], chosen: Option<&str>) -> Result<Vec<usize>> {
    if let Some(chosen) = chosen {
        let index: usize = chosen.trim().parse().map_err(|_| {
            anyhow!(
                "{DEVICE_OVERRIDE}={chosen:?}: expected an EGL device index, 0 to {}",
                ordinals.len().saturating_sub(1)
            )
        })?;
        if index >= ordinals.len() {
            bail!(
                "{DEVICE_OVERRIDE}={index}: EGL lists {} devices (0 to {})",
                ordinals.len(),
                ordinals.len().saturating_sub(1)
            );
        }
        return Ok(vec![index]);
    }
    let gpu = ordinals.iter().position(|&o| o == Some(0));
    Ok((gpu.into_iter())
        .chain((0..ordinals.len()).filter(|&i| Some(i) != gpu))
        .collect())
}

/// The CUDA number of each of EGL's devices, in EGL's order (none where the driver gives none).
pub fn cuda_ordinals() -> Result<Vec<Option<isize>>> {
    let api = api()?;
    Ok(api.cuda_ordinals(&api.devices()))
}

/// Every EGL device with its CUDA number, and the one drawn on, for `idx doctor`.
pub fn describe_devices() -> Result<String> {
    let ordinals = cuda_ordinals()?;
    let chosen = std::env::var(DEVICE_OVERRIDE).ok();
    let first = device_order(&ordinals, chosen.as_deref())?.first().copied();
    let listed: Vec<String> = (ordinals.iter().enumerate())
        .map(|(i, cuda)| {
            let cuda = cuda.map_or("no CUDA device".into(), |n| format!("CUDA device {n}"));
            let drawn = if Some(i) == first {
                ", tried first"
            } else {
                ""
            };
            format!("{i} ({cuda}{drawn})")
        })
        .collect();
    Ok(listed.join(", "))
}

fn displays() -> Result<&'static [Display]> {
    static DISPLAYS: OnceLock<std::result::Result<Vec<Display>, String>> = OnceLock::new();
    DISPLAYS
        .get_or_init(|| {
            open().map_err(|e| {
                format!(
                    "no usable EGL ({e:#}). Headless rendering needs Mesa's EGL and llvmpipe, \
                     Debian packages {PACKAGES} (`make setup` installs them)"
                )
            })
        })
        .as_deref()
        .map_err(|e| anyhow!("{e}"))
}

/// How many interchangeable displays the threads share (1 or 2), and their GL renderer.
pub fn display_count() -> Result<(usize, String)> {
    let displays = displays()?;
    Ok((displays.len(), displays[0].renderer.clone()))
}

thread_local! {
    /// The display this thread's contexts live on: threads take the displays in turn.
    static SLOT: usize = {
        static NEXT: AtomicUsize = AtomicUsize::new(0);
        NEXT.fetch_add(1, Ordering::Relaxed)
    };
}

/// Which of the displays this thread's contexts live on.
pub fn thread_display() -> Result<usize> {
    Ok(SLOT.with(|slot| *slot) % displays()?.len())
}

/// On a software rasterizer, waits until no other thread uses this thread's display, and keeps it
/// so while the guard lives: held around every GL call that makes, draws with or frees a
/// context's objects.
pub fn hold_thread_display() -> Result<Option<MutexGuard<'static, ()>>> {
    let display = &displays()?[thread_display()?];
    Ok((display.busy.as_ref()).map(|busy| busy.lock().unwrap_or_else(PoisonError::into_inner)))
}

/// An OpenGL context with a pbuffer surface, made on and used by one thread.
pub struct GlContext {
    api: &'static Api,
    display: Handle,
    context: Handle,
    surface: Handle,
}

impl GlContext {
    /// A context on this thread's display, with a `width` x `height` surface.
    pub fn new(width: usize, height: usize) -> Result<GlContext> {
        let display = &displays()?[thread_display()?];
        GlContext::on(api()?, display.handle as Handle, width, height)
    }

    fn on(api: &'static Api, display: Handle, width: usize, height: usize) -> Result<GlContext> {
        let mut config = null_mut();
        let mut found = 0;
        // SAFETY: a valid display, a NONE-terminated attribute list and room for one config.
        let chosen =
            unsafe { (api.choose_config)(display, CONFIG.as_ptr(), &mut config, 1, &mut found) };
        if chosen == 0 || found < 1 {
            return Err(api.error("eglChooseConfig (8-bit RGB, depth 24, pbuffer, OpenGL)"));
        }
        // SAFETY: eglBindAPI sets this thread's client API for the context made next.
        if unsafe { (api.bind_api)(OPENGL_API) } == 0 {
            return Err(api.error("eglBindAPI(OpenGL)"));
        }
        // SAFETY: the display and config are valid; no sharing, default attributes.
        let context = unsafe { (api.create_context)(display, config, null_mut(), [NONE].as_ptr()) };
        if context.is_null() {
            return Err(api.error("eglCreateContext"));
        }
        // EGL_WIDTH, EGL_HEIGHT.
        let size = [0x3057, width as i32, 0x3056, height as i32, NONE];
        // SAFETY: the display and config are valid, the attribute list NONE-terminated.
        let surface = unsafe { (api.create_pbuffer_surface)(display, config, size.as_ptr()) };
        if surface.is_null() {
            let error = api.error("eglCreatePbufferSurface");
            // SAFETY: the context was made above and is current nowhere.
            unsafe { (api.destroy_context)(display, context) };
            return Err(error);
        }
        Ok(GlContext {
            api,
            display,
            context,
            surface,
        })
    }

    /// Makes the context current on the calling thread (the one that made it). A context that is
    /// current already is left as it is, which spares EGL a rebinding on every frame.
    pub fn make_current(&self) -> Result<()> {
        // SAFETY: eglGetCurrentContext only reads this thread's binding.
        if unsafe { (self.api.get_current_context)() } == self.context {
            return Ok(());
        }
        // SAFETY: the handles were made together and are alive.
        let done = unsafe {
            (self.api.make_current)(self.display, self.surface, self.surface, self.context)
        };
        if done == 0 {
            return Err(self.api.error("eglMakeCurrent"));
        }
        Ok(())
    }
}

impl Drop for GlContext {
    fn drop(&mut self) {
        // SAFETY: releasing whatever is current on this thread, then destroying handles made here.
        unsafe {
            (self.api.make_current)(self.display, null_mut(), null_mut(), null_mut());
            (self.api.destroy_surface)(self.display, self.surface);
            (self.api.destroy_context)(self.display, self.context);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_processs_cuda_device_is_tried_first() {
        // Two GPUs, the second being this process's CUDA device 0, after a software device.
        assert_eq!(
            device_order(&[None, Some(1), Some(0)], None).unwrap(),
            [2, 0, 1]
        );
        // Mesa's devices have no CUDA number: EGL's order stands.
        assert_eq!(device_order(&[None; 3], None).unwrap(), [0, 1, 2]);
        assert_eq!(device_order(&[None, Some(0)], Some("0")).unwrap(), [0]);
        let err = device_order(&[None, Some(0)], Some("2")).unwrap_err();
        assert!(err.to_string().contains("EGL lists 2 devices"), "{err}");
        let err = device_order(&[None], Some("gpu1")).unwrap_err();
        assert!(err.to_string().contains("IDX_EGL_DEVICE"), "{err}");
    }

    #[test]
    fn this_machines_devices_keep_egls_order() {
        let ordinals = cuda_ordinals().unwrap();
        assert!(!ordinals.is_empty(), "EGL lists no device");
        let order = device_order(&ordinals, None).unwrap();
        match ordinals.iter().position(|&o| o == Some(0)) {
            Some(gpu) => assert_eq!(order[0], gpu),
            None => assert_eq!(order, (0..ordinals.len()).collect::<Vec<_>>()),
        }
        assert!(describe_devices().unwrap().contains("0 ("));
    }
}
