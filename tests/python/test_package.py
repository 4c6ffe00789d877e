"""The `idx` Python package (python/, built and installed by `make python`): its environments
against the CLI's stored episodes, Gymnasium's checker, its errors and its episode stores."""

import json
import pathlib
import subprocess

import numpy as np
import pytest

import idx

ROOT = pathlib.Path(__file__).resolve().parents[2]
IDX = ROOT / "target" / "release" / "idx"


def generate(tmp, config, *sets):
    """`idx generate` of a shortened config; returns the pretraining store's directory."""
    args = [str(IDX), "generate", str(ROOT / "configs" / config), "--out", str(tmp), "--threads", "2"]
    for s in sets:
        args += ["--set", s]
    done = subprocess.run(args, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    (store,) = [p for p in tmp.iterdir() if p.name == "pretrain"]
    return store


@pytest.fixture(scope="module")
def point_mass_store(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("point_mass")
    sets = ["data.pretrain_episodes=2", "data.finetune_episodes=1", "data.finetune_seeds=1", "finetune.episodes=1", "env.episode_steps=12"]
    return generate(tmp, "demo.yaml", *sets)


def replay(task, store_dir, image_size, fast, episode=0):
    """Replays a stored episode's actions in make_vec from its seed and context, drawn as the
    config drew them (`fast`: its `render.fast`); returns the stored and the replayed frames."""
    store = idx.Store(store_dir)
    entry = store.index[episode]
    stored = store.episode(episode)
    envs = idx.make_vec(task, 1, image_size=image_size, threads=1, context=entry["context"], fast=fast)
    obs, _ = envs.reset(seed=entry["seed"])
    frames = [obs["pixels"][0]]
    for action in stored["actions"]:
        obs, *_ = envs.step(action[None])
        frames.append(obs["pixels"][0])
    return stored["pixels"], np.stack(frames)


def test_point_mass_frames_equal_idx_generate(point_mass_store):
    stored, replayed = replay("point-mass", point_mass_store, 48, fast=True)
    assert stored.shape == replayed.shape == (13, 48, 48, 3)
    np.testing.assert_array_equal(stored, replayed)


def test_pick_place_frames_equal_idx_generate(tmp_path):
    sets = [
        "data.pretrain_episodes=1", "data.finetune_episodes=1", "data.finetune_seeds=1",
        "finetune.episodes=1", "data.eval_contexts=1", "env.episode_steps=6", "env.image_size=36",
    ]
    store = generate(tmp_path, "pick_place.yaml", *sets)
    stored, replayed = replay("pick-place", store, 36, fast=False)
    assert stored.shape[0] == 7
    np.testing.assert_array_equal(stored, replayed)


def test_expert_succeeds_and_episodes_autoreset():
    envs = idx.make_vec("reach", 2, pixels=False, threads=2, seed=7)
    obs, info = envs.reset(seed=7)
    assert list(info["episode_seed"]) == [7, 8]
    ended_before = np.zeros(2, bool)
    successes, restarts, next_seed = 0, 0, 9
    for _ in range(2 * envs.max_episode_steps):
        seeds = info["episode_seed"].copy()
        obs, reward, terminated, truncated, info = envs.step(info["expert_action"])
        assert not (terminated & truncated).any()
        for i in range(2):
            if ended_before[i]:
                # Next-step autoreset: a new episode at the next unused seed, nothing scored.
                assert info["episode_seed"][i] == next_seed
                assert reward[i] == 0 and not terminated[i] and not truncated[i]
                next_seed += 1
                restarts += 1
            else:
                assert info["episode_seed"][i] == seeds[i]
                assert reward[i] == float(terminated[i]), "reach stops at its first success"
        successes += int(terminated.sum())
        ended_before = terminated | truncated
    assert successes >= 4 and restarts >= 4, (successes, restarts)


def documented_expert_rates():
    """Each Meta-World task's expert success rate on idx's own 100 seeds, from the table in
    docs/metaworld.md (its last column)."""
    rates = {}
    for line in (ROOT / "docs" / "metaworld.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and cells[0] in idx.tasks():
            rates[cells[0]] = float(cells[4])
    return rates


def test_every_metaworld_expert_reaches_its_documented_rate():
    """Episodes of seeds 0-19 per task through make_vec (state only: the experts read no pixels;
    4 environments that autoreset through the seeds), against the documented rate within
    sampling noise: 3 standard errors of the difference between a 20-episode and a 100-episode
    rate, plus one episode."""
    rates = documented_expert_rates()
    assert len(rates) == 50, sorted(rates)
    episodes, misses = 20, []
    for task, documented in rates.items():
        envs = idx.make_vec(task, 4, pixels=False, threads=2, seed=0)
        obs, info = envs.reset(seed=0)
        assert "pixels" not in obs
        outcome = {}
        while len([s for s in outcome if s < episodes]) < episodes:
            seeds = info["episode_seed"].copy()
            _, _, terminated, truncated, info = envs.step(info["expert_action"])
            # Keyed by seed, so that short (successful) episodes are not counted first.
            for i in np.flatnonzero(terminated | truncated):
                outcome[int(seeds[i])] = bool(terminated[i])
        envs.close()
        rate = np.mean([outcome[s] for s in range(episodes)])
        tolerance = 3 * np.sqrt(documented * (1 - documented) * (1 / episodes + 1 / 100)) + 1 / episodes
        if abs(rate - documented) > tolerance:
            misses.append(f"{task}: {rate:.2f} over {episodes} episodes, documented {documented:.2f}")
    assert not misses, misses


def test_reset_with_a_seed_repeats_the_episode():
    envs = idx.make_vec("point-mass", 3, image_size=16, threads=2)
    first, _ = envs.reset(seed=11)
    again, _ = envs.reset(seed=11)
    for key in first:
        np.testing.assert_array_equal(first[key], again[key])
    other, _ = envs.reset(seed=12)
    # Environment i of seed 11 is environment i - 1 of seed 12.
    np.testing.assert_array_equal(first["pixels"][1:], other["pixels"][:-1])


@pytest.mark.parametrize("task", ["point-mass", "pick-place", "kitchen"])
def test_gymnasium_check_env(task):
    from gymnasium.utils.env_checker import check_env

    from idx.gym import IdxEnv

    env = IdxEnv(task, image_size=24)
    check_env(env, skip_render_check=True)
    env.close()


def test_gymnasium_vector_env_spaces():
    from idx.gym import IdxVectorEnv

    envs = IdxVectorEnv("door-open", 2, image_size=24, threads=1)
    obs, _ = envs.reset(seed=0)
    assert envs.observation_space.contains(obs)
    obs, *_ = envs.step(envs.action_space.sample())
    assert envs.observation_space.contains(obs)


def test_bad_inputs_raise_and_the_env_stays_usable():
    with pytest.raises(ValueError, match="unknown task \"pick-plate\""):
        idx.make_vec("pick-plate", 1)
    with pytest.raises(ValueError, match="num_envs"):
        idx.make_vec("point-mass", 0)
    with pytest.raises(ValueError, match="threads"):
        idx.make_vec("point-mass", 1, threads=0)
    with pytest.raises(ValueError, match="image_size"):
        idx.make_vec("point-mass", 1, image_size=2)
    with pytest.raises(ValueError, match="goal"):
        idx.make_vec("point-mass", 1, image_size=16, context=[5.0, 0.0])
    with pytest.raises(OverflowError):
        idx.make_vec("point-mass", 1, seed=-1)
    with pytest.raises(ValueError, match="split"):
        idx.make_vec_from_config(ROOT / "configs" / "demo.yaml", 1, split="test")
    with pytest.raises(ValueError, match="nowhere.yaml"):
        idx.make_vec_from_config(ROOT / "nowhere.yaml", 1)
    envs = idx.make_vec("point-mass", 2, image_size=16, threads=1)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2, 2\)"):
        envs.step(np.zeros((2, 3), np.float32))
    with pytest.raises(ValueError, match="finite"):
        envs.step(np.array([[0.0, np.nan], [0.0, 0.0]], np.float32))
    with pytest.raises(ValueError, match="options"):
        envs.reset(options={"x": 1})
    # Still usable, and float64 actions are accepted.
    obs, reward, *_ = envs.step(np.zeros((2, 2)))
    assert obs["pixels"].shape == (2, 16, 16, 3)
    envs.close()
    with pytest.raises(ValueError, match="closed"):
        envs.step(np.zeros((2, 2), np.float32))


def test_store_reads_what_idx_generate_wrote(point_mass_store, tmp_path):
    import shutil

    store = idx.Store(point_mass_store)
    assert len(store) == 2 and store.info["env"] == "PointMass"
    episode = store.episode(-1)
    assert episode["pixels"].shape == (13, 48, 48, 3) and episode["pixels"].dtype == np.uint8
    assert episode["actions"].shape == (12, 2) and episode["states"].shape == (13, 2)
    # Compressed frames (the default) cannot be memory-mapped; the same store raw reads alike.
    with pytest.raises(ValueError, match="zstd-compressed"):
        store.pixels_path(1)
    raw = tmp_path / "raw"
    shutil.copytree(point_mass_store, raw)
    done = subprocess.run([str(IDX), "store", "convert", str(raw), "--raw"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    raw_store = idx.Store(raw)
    for i in range(2):
        for name, array in store.episode(i).items():
            np.testing.assert_array_equal(raw_store.episode(i)[name], array)
    mapped = np.load(raw_store.pixels_path(1), mmap_mode="r")
    np.testing.assert_array_equal(mapped, episode["pixels"])
    with pytest.raises(IndexError):
        store.episode(2)
    with pytest.raises(ValueError, match="index.json|dataset.json"):
        idx.Store(point_mass_store.parent)


def test_a_corrupt_episode_names_its_file(point_mass_store, tmp_path):
    import shutil

    copy = tmp_path / "store"
    shutil.copytree(point_mass_store, copy)
    entry = json.loads((copy / "index.json").read_text())["episodes"][0]
    actions = copy / entry["dir"] / "actions.npy"
    data = bytearray(actions.read_bytes())
    data[-1] ^= 0xFF
    actions.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="actions.npy"):
        idx.Store(copy).episode(0)


def test_the_sampler_gathers_stored_transitions_per_seed_and_step(point_mass_store):
    store = idx.Store(point_mass_store)
    sampler = store.sampler(8, nstep=2, seed=3, objective="id")
    batch = sampler.batch(1)
    assert batch["obs"].shape == (8, 48, 48, 3) and batch["action"].shape == (8, 2, 2)
    episodes = [store.episode(i) for i in range(len(store))]
    for row, (e, t) in enumerate(batch["picks"]):
        episode = episodes[e]
        last = len(episode["actions"])
        np.testing.assert_array_equal(batch["obs"][row], episode["pixels"][t])
        np.testing.assert_array_equal(batch["next_obs"][row], episode["pixels"][min(t + 2, last)])
        np.testing.assert_array_equal(batch["target"][row], episode["targets"][t])
        # Actions stacked along the last axis; past the episode's end they are zero.
        for k in range(2):
            expected = episode["actions"][t + k] if t + k < last else np.zeros(2, np.float32)
            np.testing.assert_array_equal(batch["action"][row, :, k], expected)
    again = store.sampler(8, nstep=2, seed=3, objective="id").batch(1)
    np.testing.assert_array_equal(again["picks"], batch["picks"])
    assert not np.array_equal(sampler.batch(2)["picks"], batch["picks"])
    assert not np.array_equal(store.sampler(8, nstep=2, seed=4).batch(1)["picks"], batch["picks"])
    with pytest.raises(ValueError, match="objective"):
        store.sampler(8, objective="id2")


def test_the_python_bc_example_trains_and_evaluates(point_mass_store):
    """examples/python_bc.py, shortened: JAX BC on a store, evaluated in make_vec."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("python_bc", ROOT / "examples" / "python_bc.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    result = example.main([str(point_mass_store), "--steps", "60", "--batch", "16", "--rollouts", "3"])
    losses = result["losses"]
    assert len(losses) == 60 and all(np.isfinite(losses))
    # Cloning the expert's PD actions on a few frames: the loss must fall.
    assert np.mean(losses[-10:]) < 0.5 * np.mean(losses[:10]), losses
    # One outcome per rollout, and the rate is theirs.
    assert len(result["successes"]) == 3, result
    assert result["success"] == sum(result["successes"]) / 3
