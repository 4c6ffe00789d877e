//! Headless rendering through MuJoCo's offscreen buffer (EGL with Mesa llvmpipe), one context per
//! camera object, so each worker thread owns its own.

use anyhow::{Context, Result};
use mujoco_rs::prelude::*;
use mujoco_rs::renderer::MjRenderer;

/// The Debian packages headless rendering needs (the Makefile's APT_PACKAGES include them).
pub const EGL_PACKAGES: &str = "libegl1 libegl-mesa0 libgl1-mesa-dri libglvnd0 libgl1";

/// What to render. The defaults (all off) are fast: shadows and reflections cost most of a frame
/// on llvmpipe.
#[derive(Clone, Copy, Debug, Default)]
pub struct RenderSettings {
    pub shadows: bool,
    pub reflections: bool,
    /// MSAA in the offscreen buffer (the model's `offsamples`, 4 by default in MuJoCo).
    pub multisampling: bool,
}

impl RenderSettings {
    /// Applies the settings to a model before its renderer is made (the renderer's scene flags are
    /// not exposed, so lights and materials carry them), with an offscreen buffer of exactly
    /// `width` x `height`.
    pub fn apply(&self, model: &mut MjModel, width: usize, height: usize) {
        // SAFETY: plain writes into the model's structs and arrays, within their lengths.
        unsafe {
            let raw = model.ffi_mut();
            raw.vis.global.offwidth = width as i32;
            raw.vis.global.offheight = height as i32;
            if !self.multisampling {
                raw.vis.quality.offsamples = 0;
            }
            if !self.shadows {
                for i in 0..raw.nlight as usize {
                    *raw.light_castshadow.add(i) = false;
                }
            }
            if !self.reflections {
                for i in 0..raw.nmat as usize {
                    *raw.mat_reflectance.add(i) = 0.0;
                }
            }
        }
    }
}

/// Where a free camera looks from.
#[derive(Clone, Copy, Debug)]
pub struct FreeView {
    pub lookat: [f64; 3],
    pub distance: f64,
    pub azimuth: f64,
    pub elevation: f64,
}

/// A model camera rendering `width` x `height` RGB frames.
pub struct Camera {
    renderer: MjRenderer,
    pub width: usize,
    pub height: usize,
}

impl Camera {
    pub fn fixed(model: &MjModel, camera_id: usize, width: usize, height: usize) -> Result<Camera> {
        Camera::new(model, MjvCamera::new_fixed(camera_id), width, height)
    }

    /// A free camera looking at `lookat` from `distance`, at `azimuth` and `elevation` degrees
    /// (dm_control's `MovableCamera`); its field of view is the model's `vis.global.fovy`.
    pub fn free(model: &MjModel, view: FreeView, width: usize, height: usize) -> Result<Camera> {
        let mut camera = MjvCamera::new_free(model);
        camera.lookat = view.lookat;
        camera.distance = view.distance;
        camera.azimuth = view.azimuth;
        camera.elevation = view.elevation;
        Camera::new(model, camera, width, height)
    }

    fn new(model: &MjModel, camera: MjvCamera, width: usize, height: usize) -> Result<Camera> {
        let renderer = MjRenderer::builder()
            .width(width as u32)
            .height(height as u32)
            .camera(camera)
            .build(model)
            .map_err(|e| {
                anyhow::anyhow!(
                    "creating the offscreen renderer failed: no usable EGL ({e:?}). Headless \
                     rendering needs Mesa's EGL and llvmpipe, Debian packages {EGL_PACKAGES} \
                     (`make setup` installs them)"
                )
            })?;
        Ok(Camera {
            renderer,
            width,
            height,
        })
    }

    /// Renders the data's current state as uint8 HWC, top row first.
    pub fn render<M: mujoco_rs::wrappers::mj_model::traits::ModelType>(
        &mut self,
        data: &mut MjData<M>,
    ) -> Result<Vec<u8>> {
        self.renderer
            .sync_data(data)
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        self.renderer
            .render()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let rgb = self
            .renderer
            .rgb_flat()
            .context("the renderer has RGB off")?;
        Ok(rgb.to_vec())
    }
}
