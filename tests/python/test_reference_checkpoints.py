"""Reference checkpoints both ways (`idx import-checkpoint`, `idx export-checkpoint`) against flax
modules and learner states laid out as the reference implementation lays them out, written here
from its documented layout (docs/compare-reference.md), and saved and restored by flax's own
`checkpoints` (MessagePack). The real reference checkout is not needed."""

import csv
import json
import pathlib
import subprocess

import flax
import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from flax import struct
from flax.training import checkpoints, train_state
from safetensors.numpy import load_file

ROOT = pathlib.Path(__file__).resolve().parents[2]
IDX = ROOT / "target" / "release" / "idx"
CONFIG = ROOT / "configs" / "demo.yaml"

flax.config.update("flax_use_orbax_checkpointing", False)


class Backbone(nn.Module):
    @nn.compact
    def __call__(self, x):
        for channels, stride in zip((32, 64, 128, 256), (2, 2, 1, 1)):
            x = nn.gelu(nn.Conv(channels, (3, 3), strides=(stride, stride), padding="VALID")(x))
        return x


class SpatialSoftmax(nn.Module):
    @nn.compact
    def __call__(self, x):
        x = nn.Conv(256, (1, 1))(x)
        b, h, w, c = x.shape
        attention = nn.softmax(x.reshape(b, h * w, c), axis=1)
        px, py = jnp.meshgrid(jnp.linspace(-1, 1, w), jnp.linspace(-1, 1, h))
        ex = jnp.einsum("bpc,p->bc", attention, px.reshape(-1))
        ey = jnp.einsum("bpc,p->bc", attention, py.reshape(-1))
        return jnp.stack([ex, ey], -1).reshape(b, -1)


class Encoder(nn.Module):
    """The reference's `encoder-conv-softmax-64-norm`: its backbone is an attribute, `backbone`."""

    backbone: nn.Module

    @nn.compact
    def __call__(self, pixels):
        x = SpatialSoftmax()(self.backbone(pixels))
        return nn.tanh(nn.LayerNorm()(nn.Dense(64)(x)))


class MLP(nn.Module):
    out: int
    hidden: tuple

    @nn.compact
    def __call__(self, x):
        for width in self.hidden:
            x = nn.gelu(nn.Dense(width)(x))
        return nn.Dense(self.out)(x)


class MLPPolicy(nn.Module):
    """The reference's `policy-mlp-256-*`: an MLP made in setup as `mlp`."""

    action_dim: int

    def setup(self):
        self.mlp = MLP(self.action_dim, (256, 256))

    def __call__(self, x):
        return nn.tanh(self.mlp(x))


@struct.dataclass
class IdState:
    """The reference's inverse-dynamics `JointTrainState`."""

    phi: train_state.TrainState
    policy: train_state.TrainState
    target_predictor: train_state.TrainState


def trained_state(seed, image_size=48, action_dim=2, target_dim=2, steps=2):
    """An ID learner state a few AdamW steps in, one optax.adamw per sub-network as the reference."""
    tx = optax.adamw(optax.cosine_decay_schedule(1e-3, 100))
    keys = jax.random.split(jax.random.PRNGKey(seed), 3)
    pixels = jnp.zeros((1, image_size, image_size, 3))
    modules = [
        (Encoder(Backbone()), pixels),
        (MLPPolicy(action_dim), jnp.zeros((1, 128))),
        (MLP(target_dim, (64,)), jnp.zeros((1, 64))),
    ]
    states = [
        train_state.TrainState.create(apply_fn=m.apply, params=m.init(k, x)["params"], tx=tx)
        for (m, x), k in zip(modules, keys)
    ]
    # Jitted, as the reference's update is: its steps are then arrays, not Python ints.
    update = jax.jit(lambda s, g: s.apply_gradients(grads=jax.tree_util.tree_map(lambda p: jnp.full_like(p, g), s.params)))
    for step in range(steps):
        states = [update(s, 0.1 * (step + 1)) for s in states]
    return IdState(*states), modules


def run(*args):
    return subprocess.run([str(IDX), *map(str, args)], capture_output=True, text=True)


def import_into(reference_dir, out):
    return run("import-checkpoint", "--reference", reference_dir, "--objective", "id", "--config", CONFIG, "--out", out)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("reference")
    state, modules = trained_state(seed=0)
    checkpoints.save_checkpoint(str(tmp / "learner" / "state"), state, step=2, overwrite=True)
    return tmp, state, modules


def test_every_array_lands_under_its_idx_name_and_the_file_comes_back_byte_for_byte(saved, tmp_path):
    tmp, state, _ = saved
    done = import_into(tmp / "learner", tmp_path / "idx")
    assert done.returncode == 0, done.stderr
    arrays = load_file(str(tmp_path / "idx" / "checkpoint.safetensors"))
    layout = json.loads((tmp_path / "idx" / "checkpoint.json").read_text())
    assert layout["step"] == 2
    np.testing.assert_array_equal(arrays["params/encoder/params/SimpleConv_0/Conv_2/kernel"], state.phi.params["backbone"]["Conv_2"]["kernel"])
    np.testing.assert_array_equal(arrays["params/head/params/MLP_0/Dense_1/bias"], state.policy.params["mlp"]["Dense_1"]["bias"])
    np.testing.assert_array_equal(arrays["nu/target/params/MLP_0/Dense_0/kernel"], state.target_predictor.opt_state[0].nu["Dense_0"]["kernel"])
    np.testing.assert_array_equal(arrays["mu/encoder/params/LayerNorm_0/scale"], state.phi.opt_state[0].mu["LayerNorm_0"]["scale"])
    assert int(arrays["step"]) == 2
    # Every idx state array is taken from the reference: none is left at a default.
    assert len(arrays) == len(layout["order"]) == 3 * 24 + 1

    done = run("export-checkpoint", tmp_path / "idx", "--to-reference", tmp_path / "back")
    assert done.returncode == 0, done.stderr
    original = (tmp / "learner" / "state" / "checkpoint_2").read_bytes()
    assert (tmp_path / "back" / "state" / "checkpoint_2").read_bytes() == original

    # And idx -> reference -> idx gives the same safetensors file.
    done = import_into(tmp_path / "back", tmp_path / "again")
    assert done.returncode == 0, done.stderr
    again = (tmp_path / "again" / "checkpoint.safetensors").read_bytes()
    assert again == (tmp_path / "idx" / "checkpoint.safetensors").read_bytes()


def test_flax_restores_an_exported_idx_checkpoint_into_the_reference_state(saved, tmp_path):
    tmp, state, modules = saved
    assert import_into(tmp / "learner", tmp_path / "idx").returncode == 0
    assert run("export-checkpoint", tmp_path / "idx", "--to-reference", tmp_path / "out").returncode == 0
    target, _ = trained_state(seed=1, steps=0)
    restored = checkpoints.restore_checkpoint(str(tmp_path / "out" / "state"), target)
    pixels = jax.random.uniform(jax.random.PRNGKey(3), (4, 48, 48, 3))
    encoder = modules[0][0]
    expected = encoder.apply({"params": state.phi.params}, pixels)
    np.testing.assert_array_equal(encoder.apply({"params": restored.phi.params}, pixels), expected)
    assert int(restored.policy.step) == 2
    np.testing.assert_array_equal(restored.policy.opt_state[0].mu["mlp"]["Dense_2"]["kernel"], state.policy.opt_state[0].mu["mlp"]["Dense_2"]["kernel"])


def test_missing_and_misshapen_tensors_are_named(saved, tmp_path):
    _, state, _ = saved
    phi = dict(state.phi.params)
    phi.pop("LayerNorm_0")
    policy = jax.tree_util.tree_map(lambda x: x, dict(state.policy.params))
    policy["mlp"] = dict(policy["mlp"])
    policy["mlp"]["Dense_2"] = {"bias": jnp.zeros(3), "kernel": jnp.zeros((256, 3))}
    broken = state.replace(phi=state.phi.replace(params=phi), policy=state.policy.replace(params=policy))
    checkpoints.save_checkpoint(str(tmp_path / "broken" / "state"), broken, step=2, overwrite=True)
    done = import_into(tmp_path / "broken", tmp_path / "idx")
    assert done.returncode != 0
    assert "phi/params/LayerNorm_0/scale (idx params/encoder/params/LayerNorm_0/scale)" in done.stderr
    assert "policy/params/mlp/Dense_2/kernel: float32 [256, 3], idx params/head/params/MLP_0/Dense_2/kernel wants float32 [256, 2]" in done.stderr
    assert not (tmp_path / "idx" / "checkpoint.json").exists()


def test_a_config_finetunes_from_an_imported_checkpoint(saved, tmp_path):
    """`pretrain.from_checkpoint` takes the imported encoder as the stage's result."""
    tmp, state, _ = saved
    assert import_into(tmp / "learner", tmp_path / "idx").returncode == 0
    sets = [
        f"pretrain.from_checkpoint={{id: {tmp_path / 'idx'}}}",
        "data.pretrain_episodes=2",
        "data.finetune_episodes=1",
        "data.finetune_seeds=1",
        "finetune.episodes=1",
        "finetune.steps=2",
        "finetune.representations=[id]",
        "eval.episodes=2",
        "env.episode_steps=12",
    ]
    args = ["run", CONFIG, "--out", tmp_path / "run"]
    for s in sets:
        args += ["--set", s]
    done = run(*args)
    assert done.returncode == 0, done.stderr
    stage = tmp_path / "run" / "pretrain" / "id-n1"
    assert json.loads((stage / "done.json").read_text())["steps"] == 2
    encoder = load_file(str(stage / "checkpoint.safetensors"))["params/encoder/params/Dense_0/kernel"]
    np.testing.assert_array_equal(encoder, state.phi.params["Dense_0"]["kernel"])
    head = tmp_path / "run" / "finetune" / "id" / "seed-0"
    evaluation = json.loads((head / "eval.json").read_text())
    # The count must be the rollouts' own: eval.csv's success column, one row per rollout.
    with open(head / "eval.csv") as f:
        rollouts = list(csv.DictReader(f))
    assert evaluation["episodes"] == len(rollouts) == 2
    assert evaluation["successes"] == sum(int(float(r["success"])) for r in rollouts)
    assert (tmp_path / "run" / "summary.json").exists()
