//! Where each idx parameter sits in the reference implementation's learner state
//! (docs/compare-reference.md "Names"): the one table both checkpoint directions and
//! `idx compare-reference` use.
//!
//! An idx parameter is `params/<sub-network>/params/<module path>` (the manifest's name); the
//! reference keeps one flax `TrainState` per sub-network, as a field of the learner's
//! `JointTrainState`, so the same array is `<field>/params/<module path>`, with the module path
//! spelled the reference's way (its conv backbone is `backbone`, its policy MLP `mlp`, its target
//! MLP has no wrapper).

use anyhow::{bail, Result};

/// One idx sub-network (or part of one) in a reference field.
struct Part {
    /// idx's sub-network, the second component of a manifest name.
    sub: &'static str,
    /// The part of that sub-network this entry covers (empty: all of it).
    idx_prefix: &'static str,
    /// The reference `JointTrainState` field.
    field: &'static str,
    /// Where the part sits inside that field's parameters.
    ref_prefix: &'static str,
    /// Module renames, idx's prefix to the reference's.
    renames: &'static [(&'static str, &'static str)],
}

/// A reference field that idx does not have.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReferenceOnly {
    /// `None` in the reference's state (a learner option that is off).
    Nil,
    /// A second encoder the reference allocates and never trains (`psi`, with
    /// `share_encoder`); export writes the trained encoder's state there.
    CopyOf(&'static str),
}

/// The reference learner state of one idx objective.
pub struct Learner {
    /// The reference's `JointTrainState` fields, in its declaration order (the file's order).
    pub fields: &'static [&'static str],
    parts: &'static [Part],
    pub reference_only: &'static [(&'static str, ReferenceOnly)],
}

const ENCODER: &[(&str, &str)] = &[("SimpleConv_0/", "backbone/")];
const POLICY_MLP: &[(&str, &str)] = &[("MLP_0/", "mlp/")];
const TARGET_MLP: &[(&str, &str)] = &[("MLP_0/", "")];
const SAME: &[(&str, &str)] = &[];
const DECODER: &[(&str, &str)] = &[("PaddedConvTranspose_", "ConvTranspose_")];

const fn part(
    sub: &'static str,
    field: &'static str,
    renames: &'static [(&'static str, &'static str)],
) -> Part {
    Part {
        sub,
        idx_prefix: "",
        field,
        ref_prefix: "",
        renames,
    }
}

const TARGET: Part = part("target", "target_predictor", TARGET_MLP);
const DEBUG_POLICY: Part = part("policy", "policy", POLICY_MLP);

/// `inverse_dynamics_learner.JointTrainState`.
const ID: Learner = Learner {
    fields: &["phi", "policy", "target_predictor"],
    parts: &[
        part("encoder", "phi", ENCODER),
        part("head", "policy", POLICY_MLP),
        TARGET,
    ],
    reference_only: &[],
};

/// `bc_learner.JointTrainState` with `policy-conv-softmax-64-norm-0.1` and `predict_target`.
const BC: Learner = Learner {
    fields: &["policy", "target_predictor"],
    parts: &[
        Part {
            ref_prefix: "encoder/",
            ..part("encoder", "policy", ENCODER)
        },
        Part {
            ref_prefix: "mlp_policy/",
            ..part("policy", "policy", POLICY_MLP)
        },
        TARGET,
    ],
    reference_only: &[],
};

/// `contrastive_learner.JointTrainState`; FD-i includes the action, Cont does not.
const CONTRASTIVE_FIELDS: &[&str] = &[
    "phi",
    "phi_projector",
    "psi",
    "psi_projector",
    "policy",
    "target_predictor",
    "action_encoder",
];

const FD_I: Learner = Learner {
    fields: CONTRASTIVE_FIELDS,
    parts: &[
        part("encoder", "phi", ENCODER),
        part("action_encoder", "action_encoder", SAME),
        part("projector_sa", "phi_projector", SAME),
        part("projector_next", "psi_projector", SAME),
        DEBUG_POLICY,
        TARGET,
    ],
    reference_only: &[("psi", ReferenceOnly::CopyOf("phi"))],
};

const CONT: Learner = Learner {
    fields: CONTRASTIVE_FIELDS,
    parts: &[
        part("encoder", "phi", ENCODER),
        part("projector_a", "phi_projector", SAME),
        part("projector_b", "psi_projector", SAME),
        DEBUG_POLICY,
        TARGET,
    ],
    reference_only: &[
        ("psi", ReferenceOnly::CopyOf("phi")),
        ("action_encoder", ReferenceOnly::Nil),
    ],
};

/// `reconstruction_learner.JointTrainState`.
const FD_E: Learner = Learner {
    fields: &[
        "encoder",
        "action_encoder",
        "decoder",
        "policy",
        "target_predictor",
    ],
    parts: &[
        part("encoder", "encoder", ENCODER),
        part("action_encoder", "action_encoder", SAME),
        part("decoder", "decoder", DECODER),
        DEBUG_POLICY,
        TARGET,
    ],
    reference_only: &[],
};

/// `bc_learner.JointTrainState` of the Pixels+Aug baseline (no target head).
const PIXELS_AUG: Learner = Learner {
    fields: &["policy", "target_predictor"],
    parts: &[
        Part {
            idx_prefix: "encoder/",
            ref_prefix: "encoder/",
            ..part("policy", "policy", ENCODER)
        },
        Part {
            idx_prefix: "head/",
            ref_prefix: "mlp_policy/",
            ..part("policy", "policy", POLICY_MLP)
        },
    ],
    reference_only: &[("target_predictor", ReferenceOnly::Nil)],
};

/// `bc_learner.JointTrainState` of a finetuning head or the States baseline: `policy-mlp-256-0.1`.
const STATE_POLICY: Learner = Learner {
    fields: &["policy", "target_predictor"],
    parts: &[DEBUG_POLICY],
    reference_only: &[("target_predictor", ReferenceOnly::Nil)],
};

/// The reference learner state of the shape set objective `objective` (`id`, `pixels_aug`, ...).
pub fn learner(objective: &str) -> Result<&'static Learner> {
    Ok(match objective {
        "id" => &ID,
        "bc" => &BC,
        "fd_i" => &FD_I,
        "fd_e" => &FD_E,
        "cont" => &CONT,
        "pixels_aug" => &PIXELS_AUG,
        "finetune_bc" | "states" => &STATE_POLICY,
        other => bail!(
            "the reference has no learner state for {other:?} (id, bc, fd_i, fd_e, cont, \
             pixels_aug, finetune_bc and states have one)"
        ),
    })
}

/// Where one idx parameter sits in the reference: its field and its path inside that field's
/// parameters (`backbone/Conv_0/kernel`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ReferenceName {
    pub field: &'static str,
    pub path: String,
}

impl ReferenceName {
    /// The array's path in the reference's state dict: `field/params/path`.
    pub fn params_path(&self) -> String {
        format!("{}/params/{}", self.field, self.path)
    }
}

impl Learner {
    /// The reference name of the idx parameter `name` (`params/encoder/params/Dense_0/bias`).
    pub fn reference_name(&self, name: &str) -> Result<ReferenceName> {
        let Some(rest) = name.strip_prefix("params/") else {
            bail!("{name:?} is not a parameter (manifest parameters start with params/)")
        };
        for part in self.parts {
            let Some(inner) = rest
                .strip_prefix(part.sub)
                .and_then(|r| r.strip_prefix("/params/"))
                .and_then(|r| r.strip_prefix(part.idx_prefix))
            else {
                continue;
            };
            let renamed = part
                .renames
                .iter()
                .find_map(|(from, to)| inner.strip_prefix(from).map(|r| format!("{to}{r}")))
                .unwrap_or_else(|| inner.to_string());
            return Ok(ReferenceName {
                field: part.field,
                path: format!("{}{renamed}", part.ref_prefix),
            });
        }
        bail!("no reference field holds {name:?}")
    }

    /// The fields idx's parameters fill (every field but the reference-only ones).
    pub fn mapped_fields(&self) -> impl Iterator<Item = &'static str> + '_ {
        self.fields
            .iter()
            .copied()
            .filter(|f| !self.reference_only.iter().any(|(r, _)| r == f))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn name(objective: &str, idx: &str) -> (String, String) {
        let n = learner(objective).unwrap().reference_name(idx).unwrap();
        (n.field.to_string(), n.path)
    }

    #[test]
    fn each_sub_network_lands_in_its_reference_field_under_the_reference_module_names() {
        let pairs = [
            (
                "id",
                "params/encoder/params/SimpleConv_0/Conv_3/kernel",
                "phi",
                "backbone/Conv_3/kernel",
            ),
            (
                "id",
                "params/encoder/params/SpatialSoftmax_0/Conv_0/bias",
                "phi",
                "SpatialSoftmax_0/Conv_0/bias",
            ),
            (
                "id",
                "params/head/params/MLP_0/Dense_2/bias",
                "policy",
                "mlp/Dense_2/bias",
            ),
            (
                "id",
                "params/target/params/MLP_0/Dense_1/kernel",
                "target_predictor",
                "Dense_1/kernel",
            ),
            (
                "bc",
                "params/encoder/params/Dense_0/kernel",
                "policy",
                "encoder/Dense_0/kernel",
            ),
            (
                "bc",
                "params/policy/params/MLP_0/Dense_0/bias",
                "policy",
                "mlp_policy/mlp/Dense_0/bias",
            ),
            (
                "fd_i",
                "params/projector_sa/params/MLP_0/Dense_1/bias",
                "phi_projector",
                "MLP_0/Dense_1/bias",
            ),
            (
                "fd_e",
                "params/decoder/params/PaddedConvTranspose_4/kernel",
                "decoder",
                "ConvTranspose_4/kernel",
            ),
            (
                "fd_e",
                "params/action_encoder/params/LayerNorm_0/scale",
                "action_encoder",
                "LayerNorm_0/scale",
            ),
            (
                "cont",
                "params/projector_b/params/MLP_0/Dense_0/kernel",
                "psi_projector",
                "MLP_0/Dense_0/kernel",
            ),
            (
                "pixels_aug",
                "params/policy/params/encoder/SimpleConv_0/Conv_0/bias",
                "policy",
                "encoder/backbone/Conv_0/bias",
            ),
            (
                "pixels_aug",
                "params/policy/params/head/MLP_0/Dense_2/kernel",
                "policy",
                "mlp_policy/mlp/Dense_2/kernel",
            ),
            (
                "finetune_bc",
                "params/policy/params/MLP_0/Dense_1/bias",
                "policy",
                "mlp/Dense_1/bias",
            ),
        ];
        for (objective, idx, field, path) in pairs {
            assert_eq!(
                name(objective, idx),
                (field.into(), path.into()),
                "{objective} {idx}"
            );
        }
    }

    #[test]
    fn names_outside_the_table_are_refused() {
        let id = learner("id").unwrap();
        assert!(id
            .reference_name("params/decoder/params/Dense_0/kernel")
            .is_err());
        assert!(id
            .reference_name("mu/encoder/params/Dense_0/kernel")
            .is_err());
        assert!(learner("resnet18").is_err());
    }
}
