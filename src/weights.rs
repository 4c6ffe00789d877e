//! Weights that users bring: the frozen ResNet-18 of the ImageNet (timm) and R3M baselines, which
//! idx does not bundle. A safetensors file holds torchvision's state-dict names
//! (`conv1.weight`, `layer1.0.bn1.running_var`, …), under one common prefix or none (R3M's
//! checkpoints say `module.convnet.`); `fc.*` and `num_batches_tracked` are ignored.
//! `jax_export/convert_weights.py` writes such a file from timm or R3M.

use crate::artifacts::ShapeSet;
use crate::runtime::{Buffer, Client};
use anyhow::{bail, ensure, Context, Result};
use std::path::Path;

/// The exported graph's parameter names are `params/resnet18/<torchvision name>`.
const PARAM_PREFIX: &str = "params/resnet18/";

/// The encoder parameters of `set` (the resnet18 shape set) from `path`, uploaded in its order.
pub fn load_resnet(client: &Client, set: &ShapeSet, path: &Path) -> Result<Vec<Buffer>> {
    ensure!(
        path.exists(),
        "{} does not exist. idx does not bundle ResNet-18 weights: convert timm's \
         resnet18 or R3M's with jax_export/convert_weights.py on a machine that has them (README: \
         Bring your own weights)",
        path.display()
    );
    let tensors = crate::safetensors::Tensors::read(path)?;
    let prefix = stem_prefix(&tensors)?;
    let specs = &set.graph("encode")?.inputs[..set.num_params];
    let mut out = Vec::with_capacity(specs.len());
    for spec in specs {
        let name = spec
            .name
            .strip_prefix(PARAM_PREFIX)
            .with_context(|| format!("{} is not a ResNet-18 parameter", spec.name))?;
        let (found, bytes) = tensors.get(&format!("{prefix}{name}"))?.with_context(|| {
            format!(
                "{} has no tensor {prefix}{name}; expected torchvision's resnet18 names",
                path.display()
            )
        })?;
        ensure!(
            found.shape == spec.shape && found.dtype == spec.dtype,
            "{}: {prefix}{name} is {} {:?}, ResNet-18 needs {} {:?}",
            path.display(),
            found.dtype,
            found.shape,
            spec.dtype,
            spec.shape
        );
        out.push(client.upload(bytes, spec.element_type()?, &spec.shape)?);
    }
    Ok(out)
}

/// The prefix before the stem convolution's `conv1.weight` (the one outside `layer*`).
fn stem_prefix(tensors: &crate::safetensors::Tensors) -> Result<String> {
    let stems: Vec<&str> = tensors
        .names()
        .filter_map(|n| n.strip_suffix("conv1.weight"))
        .filter(|p| (p.is_empty() || p.ends_with('.')) && !p.contains("layer"))
        .collect();
    match stems.as_slice() {
        [prefix] => Ok(prefix.to_string()),
        [] => bail!(
            "{}: no stem convolution (conv1.weight); not a torchvision-style ResNet-18",
            tensors.path.display()
        ),
        many => bail!(
            "{}: several networks ({many:?} before conv1.weight); keep one",
            tensors.path.display()
        ),
    }
}
