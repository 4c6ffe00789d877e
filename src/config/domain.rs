//! The names a config speaks in: the pretraining objectives, the representations a policy head
//! reads, and the environments, with what each implies (crops, feature widths, whether the
//! context shows).

use super::CropConfig;
use clap::ValueEnum;
use serde::{Deserialize, Serialize};

#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Deserialize,
    Serialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// Inverse dynamics.
    Id,
    /// Behavior cloning.
    Bc,
    /// Implicit (contrastive) forward dynamics.
    FdI,
    /// Explicit forward dynamics (pixel reconstruction).
    FdE,
    /// Static contrastive (two crops of one frame).
    Cont,
}

impl Objective {
    /// Every objective, in the paper's order.
    pub fn all() -> &'static [Objective] {
        Objective::value_variants()
    }

    /// The objective a config names (`id`, `fd_i`, ...).
    pub fn from_name(name: &str) -> Option<Objective> {
        Objective::all().iter().copied().find(|o| o.name() == name)
    }

    pub fn name(self) -> &'static str {
        match self {
            Objective::Id => "id",
            Objective::Bc => "bc",
            Objective::FdI => "fd_i",
            Objective::FdE => "fd_e",
            Objective::Cont => "cont",
        }
    }

    /// The n-step horizon its graph is exported and trained at for a config's `nstep`: Cont sees
    /// no action, so its one graph serves every horizon.
    pub fn horizon(self, nstep: u32) -> u32 {
        if self == Objective::Cont {
            1
        } else {
            nstep
        }
    }

    /// Whether the objective randomly crops its frames while training (FD-e reconstructs pixels
    /// and never does).
    pub fn crops(self) -> bool {
        self != Objective::FdE
    }

    /// Whether it crops two frames, o and o', that one shared crop can cover.
    pub fn crops_a_pair(self) -> bool {
        matches!(self, Objective::Id | Objective::FdI)
    }

    /// The crop this objective's graph applies under `crop`: the reference's where it never
    /// crops, and an unshared one where it sees one frame.
    pub fn effective_crop(self, crop: CropConfig) -> CropConfig {
        if !self.crops() {
            return CropConfig::default();
        }
        CropConfig {
            pad: crop.pad,
            shared: crop.shared && self.crops_a_pair(),
        }
    }
}

/// What a policy head reads: a frozen encoder pretrained by one of the objectives, or a baseline.
/// Configs name it as the objective does (`id`, `fd_i`, ...) or `pixels_aug`, `states`, `imagenet`,
/// `r3m`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Deserialize, Serialize)]
#[serde(try_from = "String", into = "String")]
pub enum Representation {
    Pretrained(Objective),
    PixelsAug,
    States,
    /// A frozen ImageNet ResNet-18 (timm's), on weights the user brings (`finetune.weights`).
    Imagenet,
    /// A frozen R3M ResNet-18, on weights the user brings (`finetune.weights`).
    R3m,
}

impl TryFrom<String> for Representation {
    type Error = String;

    fn try_from(name: String) -> Result<Representation, String> {
        Representation::paper_order()
            .into_iter()
            .find(|r| r.name() == name)
            .ok_or_else(|| {
                let known: Vec<&str> = (Representation::paper_order().iter())
                    .map(|r| r.name())
                    .collect();
                format!(
                    "unknown representation {name:?}, expected one of {}",
                    known.join(", ")
                )
            })
    }
}

impl From<Representation> for String {
    fn from(representation: Representation) -> String {
        representation.name().to_string()
    }
}

/// The width of the frozen encoders' features: the pretrained ones, and the brought ResNet-18.
pub const FEATURES: u32 = 64;
pub const RESNET_FEATURES: u32 = 512;

impl Representation {
    /// Every representation in the paper's order (its figures and tables): the objectives, then
    /// the brought encoders and the scratch baselines.
    pub fn paper_order() -> Vec<Representation> {
        let pretrained = Objective::all().iter().copied();
        (pretrained.map(Representation::Pretrained))
            .chain([
                Representation::Imagenet,
                Representation::R3m,
                Representation::PixelsAug,
                Representation::States,
            ])
            .collect()
    }

    /// The config's (and the run directory's) name of the representation.
    pub fn name(self) -> &'static str {
        match self {
            Representation::Pretrained(objective) => objective.name(),
            Representation::PixelsAug => "pixels_aug",
            Representation::States => "states",
            Representation::Imagenet => "imagenet",
            Representation::R3m => "r3m",
        }
    }

    /// Whether the representation is a frozen network on weights the user brings.
    pub fn brings_weights(self) -> bool {
        matches!(self, Representation::Imagenet | Representation::R3m)
    }

    /// The width of the features the policy head reads, for a frozen encoder.
    pub fn feature_width(self) -> Option<u32> {
        match self {
            Representation::PixelsAug | Representation::States => None,
            r if r.brings_weights() => Some(RESNET_FEATURES),
            _ => Some(FEATURES),
        }
    }

    /// The pretraining objective behind a representation; none for the baselines.
    pub fn encoder(self) -> Option<Objective> {
        match self {
            Representation::Pretrained(objective) => Some(objective),
            _ => None,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EnvName {
    Synthetic,
    PointMass,
    PickPlace,
    Door,
    MetaworldMl45,
    MetaworldR3m,
    Kitchen,
    /// Demonstrations imported from another format (`idx import lerobot`, `idx import robomimic`),
    /// named by `data.import`: no simulator, so finetuned policies are evaluated offline.
    Imported,
}

impl EnvName {
    /// Whether idx can simulate the env (an imported dataset has no simulator).
    pub fn has_simulator(self) -> bool {
        !matches!(self, EnvName::Imported | EnvName::Synthetic)
    }

    /// Whether the first frame reveals the context (the paper's "inferrable": door and the
    /// Meta-World splits show which task it is); in the others it is latent.
    pub fn context_is_inferrable(self) -> bool {
        matches!(
            self,
            EnvName::Door | EnvName::MetaworldMl45 | EnvName::MetaworldR3m
        )
    }
}
