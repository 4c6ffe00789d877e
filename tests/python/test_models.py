"""`idx.Encoder` and `idx.Policy` (python/src/models.rs) against the CLI's own outputs: the
encoder's features equal those `idx run` stored, and examples/policy_loop.py, driving
`idx.make_vec` with `idx.Policy`, reproduces `idx run`'s evaluation episode for episode."""

import csv
import json
import pathlib
import subprocess
import sys

import numpy as np
import pytest

import idx

ROOT = pathlib.Path(__file__).resolve().parents[2]
IDX = ROOT / "target" / "release" / "idx"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A short smoke run: ID pretrained, its policy and the States baseline finetuned on 4 seeds,
    each representation's 4 heads trained as one vmapped chunk (their weights live in the chunk's
    checkpoint, which each head's head.json names relative to where the run started)."""
    tmp = tmp_path_factory.mktemp("models")
    sets = [
        "pretrain.objectives=[id]", "finetune.representations=[id, states]", "data.finetune_seeds=4",
        "pretrain.steps=60", "finetune.steps=60", "eval.videos=0", "finetune.head_width=4",
    ]
    args = [str(IDX), "run", str(ROOT / "configs/smoke.yaml"), "--out", "run", "--threads", "2"]
    for s in sets:
        args += ["--set", s]
    done = subprocess.run(args, capture_output=True, text=True, cwd=tmp)
    assert done.returncode == 0, done.stderr
    assert (tmp / "run/finetune/id/seed-2/head.json").exists()
    return tmp / "run"


def test_the_encoder_equals_idx_own_encoding(run):
    stage = run / "pretrain" / "id-n1"
    encoder = idx.Encoder(stage)
    pixels = np.load(stage / "probe_pixels.npy")
    expected = np.load(stage / "probe_encodings.npy")
    assert (encoder.image_size, encoder.features) == (48, 64)
    features = encoder.encode(pixels)
    assert features.shape == expected.shape and features.dtype == np.float32
    np.testing.assert_allclose(features, expected, rtol=0, atol=1e-6)
    # Any batch size, padded to the exported one; a single frame gives one vector.
    np.testing.assert_allclose(encoder.encode(np.concatenate([pixels] * 3)[:7])[4:], expected[:3], atol=1e-6)
    np.testing.assert_allclose(encoder.encode(pixels[1]), expected[1], atol=1e-6)


@pytest.mark.parametrize("seed_index", [0, 2])
def test_the_policy_loop_equals_idx_evaluation_episode_for_episode(run, seed_index):
    sys.path.insert(0, str(ROOT / "examples"))
    import policy_loop

    ours = policy_loop.main([str(run), "--representation", "id", "--seed-index", str(seed_index), "--fast"])
    with open(run / f"finetune/id/seed-{seed_index}/eval.csv") as f:
        theirs = [
            {"seed": int(r["seed"]), "success": r["success"] == "1", "first_success_step": int(r["first_success_step"])}
            for r in csv.DictReader(f)
        ]
    assert len(ours) == len(theirs) == 4
    assert ours == theirs


def test_a_states_policy_reads_states(run):
    policy = idx.Policy(run / "finetune/states/seed-0")
    assert (policy.representation, policy.action_dim) == ("states", 2)
    actions = policy.act(np.zeros((5, 2), np.float32))
    assert actions.shape == (5, 2) and np.all(np.abs(actions) <= 1)
    with pytest.raises(TypeError, match="float32"):
        policy.act(np.zeros((5, 2), np.float64))
    # Any memory order reads in logical order: a transposed (Fortran-ordered) batch too.
    states = np.arange(10, dtype=np.float32).reshape(5, 2) / 10
    np.testing.assert_array_equal(policy.act(np.asfortranarray(states)), policy.act(states))
    np.testing.assert_array_equal(policy.act(states.T.copy().T), policy.act(states))


def test_bad_inputs_raise_clear_errors(run):
    policy = idx.Policy(run / "finetune/id/seed-0")
    with pytest.raises(TypeError, match=r"obs must be uint8 \(N, 48, 48, 3\), got float32"):
        policy.act(np.zeros((2, 48, 48, 3), np.float32))
    with pytest.raises(ValueError, match=r"shape \(N, 48, 48, 3\).*got \[2, 64, 64, 3\]"):
        policy.act(np.zeros((2, 64, 64, 3), np.uint8))
    with pytest.raises(ValueError, match="no checkpoint.json"):
        idx.Encoder(run / "pretrain")
    with pytest.raises(ValueError, match="not a policy directory"):
        idx.Policy(run / "pretrain" / "id-n1")
    with pytest.raises(ValueError, match="device must be"):
        idx.Encoder(run / "pretrain" / "id-n1", device="tpu")
