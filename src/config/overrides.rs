//! `--set key=value` overrides: dotted keys into a config, parsed and validated like the file's
//! own values, with errors that name the override.

use anyhow::{bail, ensure, Context, Result};
use serde_yaml::{Mapping, Value};
use std::path::Path;

/// One `--set key=value`: `value` is YAML (`200`, `1.0e-3`, `[id, bc]`, `true`).
#[derive(Clone, Debug, PartialEq)]
pub struct Override {
    pub key: String,
    pub value: String,
}

impl std::str::FromStr for Override {
    type Err = String;

    fn from_str(text: &str) -> std::result::Result<Override, String> {
        let (key, value) = text
            .split_once('=')
            .ok_or_else(|| format!("`{text}` is not KEY=VALUE (e.g. pretrain.steps=200)"))?;
        let key = key.trim();
        if !is_dotted_key(key) {
            return Err(format!(
                "`{text}`: the key must be dotted names, e.g. pretrain.steps"
            ));
        }
        Ok(Override {
            key: key.to_string(),
            value: value.trim().to_string(),
        })
    }
}

impl std::fmt::Display for Override {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "--set {}={}", self.key, self.value)
    }
}

/// Whether `key` is dotted names (`pretrain.steps`): no empty part.
pub fn is_dotted_key(key: &str) -> bool {
    !key.is_empty() && key.split('.').all(|part| !part.is_empty())
}

/// A run's name: the config's `name`, then `-key=value` for every override, in order, with the
/// value's YAML kept to characters a directory name can hold (`demo-pretrain.steps=200`,
/// `demo-finetune.representations=id_bc`).
pub fn run_name(name: &str, overrides: &[Override]) -> String {
    let mut out = name.to_string();
    for item in overrides {
        let mut value = String::new();
        for c in item.value.chars() {
            if c.is_ascii_alphanumeric() || "._+-".contains(c) {
                value.push(c);
            } else if (c == ',' || c == '/' || c.is_whitespace()) && !value.ends_with('_') {
                value.push('_');
            }
        }
        out.push_str(&format!("-{}={}", item.key, value.trim_matches('_')));
    }
    out
}

/// The config text with `overrides` applied in order, each checked against the schema as it is
/// applied, so that an unknown key or a value of the wrong type names its `--set`.
pub fn apply<T: serde::de::DeserializeOwned>(
    text: &str,
    path: &Path,
    overrides: &[Override],
) -> Result<String> {
    let mut tree: Value = serde_yaml::from_str(text).map_err(|e| super::yaml_error(path, e))?;
    for item in overrides {
        let value: Value = serde_yaml::from_str(&item.value)
            .with_context(|| format!("{}: {item}: the value is not YAML", path.display()))?;
        set(&mut tree, &item.key, value).with_context(|| format!("{}: {item}", path.display()))?;
        if let Err(e) = serde_yaml::from_value::<T>(tree.clone()) {
            bail!("{}: {item}: {e}", path.display());
        }
    }
    Ok(serde_yaml::to_string(&tree)?)
}

/// Sets the dotted `key` in `tree`, creating sections that the file leaves out.
fn set(tree: &mut Value, key: &str, value: Value) -> Result<()> {
    let parts: Vec<&str> = key.split('.').collect();
    let mut node = tree;
    for (depth, part) in parts.iter().enumerate() {
        if node.is_null() {
            *node = Value::Mapping(Mapping::new());
        }
        let here = parts[..depth].join(".");
        let map = node
            .as_mapping_mut()
            .with_context(|| format!("`{here}` is not a section, so it has no key `{part}`"))?;
        let name = Value::String(part.to_string());
        if depth + 1 == parts.len() {
            map.insert(name, value);
            return Ok(());
        }
        node = map.entry(name).or_insert(Value::Null);
    }
    unreachable!("a key has at least one part")
}

/// Where a validation error about `key` points: the override that set it, if any.
pub fn set_by<'a>(overrides: &'a [Override], key: &str) -> Option<&'a Override> {
    overrides.iter().rev().find(|o| o.key == key)
}

/// Refuses overrides that repeat a key, which would hide the first.
pub fn check_distinct(overrides: &[Override]) -> Result<()> {
    for (i, item) in overrides.iter().enumerate() {
        ensure!(
            !overrides[..i].iter().any(|o| o.key == item.key),
            "{item}: `{}` is set twice",
            item.key
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_key_value() {
        let o: Override = "pretrain.steps=200".parse().unwrap();
        assert_eq!(
            (o.key.as_str(), o.value.as_str()),
            ("pretrain.steps", "200")
        );
        assert!("pretrain.steps".parse::<Override>().is_err());
        assert!("pretrain..steps=1".parse::<Override>().is_err());
        assert!("=1".parse::<Override>().is_err());
    }

    #[test]
    fn a_run_is_named_by_its_config_and_overrides() {
        let overrides: Vec<Override> = ["pretrain.steps=200", "finetune.representations=[id, bc]"]
            .iter()
            .map(|s| s.parse().unwrap())
            .collect();
        assert_eq!(run_name("demo", &[]), "demo");
        assert_eq!(
            run_name("demo", &overrides),
            "demo-pretrain.steps=200-finetune.representations=id_bc"
        );
        let weights: Override = "finetune.weights={imagenet: /w/r18.safetensors}"
            .parse()
            .unwrap();
        assert_eq!(
            run_name("demo", &[weights]),
            "demo-finetune.weights=imagenet_w_r18.safetensors"
        );
    }

    #[test]
    fn sets_nested_keys_and_creates_sections() {
        let mut tree: Value = serde_yaml::from_str("a:\n  b: 1\n").unwrap();
        set(&mut tree, "a.b", Value::from(2)).unwrap();
        set(&mut tree, "c.d", Value::from(3)).unwrap();
        assert_eq!(
            serde_yaml::to_string(&tree).unwrap(),
            "a:\n  b: 2\nc:\n  d: 3\n"
        );
        let err = set(&mut tree, "a.b.c", Value::from(4)).unwrap_err();
        assert!(format!("{err}").contains("`a.b` is not a section"), "{err}");
    }
}
