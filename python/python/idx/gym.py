"""Gymnasium views of idx's environments: `IdxEnv` (one environment, `gymnasium.Env`) and
`IdxVectorEnv` (`gymnasium.vector.VectorEnv`, next-step autoreset). Spaces: `pixels` uint8
(H, W, 3), always for `IdxEnv` and for `IdxVectorEnv` unless its keyword arguments, passed to
`idx.make_vec`, say `pixels=False`; `state` and `goal` float32 within a loose ±1000 (positions in
metres, orderings as small integers); actions float32 in [-1, 1]."""

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector.utils import batch_space

from . import make_vec


def _observation_space(envs):
    size = envs.image_size
    loose = lambda width: spaces.Box(-1e3, 1e3, (width,), np.float32)  # noqa: E731
    parts = dict(state=loose(envs.state_dim), goal=loose(envs.context_dim))
    if envs.pixels:
        parts["pixels"] = spaces.Box(0, 255, (size, size, 3), np.uint8)
    return spaces.Dict(parts)


def _action_space(envs):
    return spaces.Box(-1.0, 1.0, (envs.action_dim,), np.float32)


def _first(batch):
    return {key: value[0] for key, value in batch.items()}


class IdxEnv(gymnasium.Env):
    """One idx environment. `reset(seed=s)` starts the episode at seed s (the seed `idx generate`
    records per episode); without one, the next seed after the last episode's."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, task, image_size=84, seed=0, context=None, render_mode=None):
        self.envs = make_vec(task, 1, image_size=image_size, threads=1, seed=seed, context=context)
        self.observation_space = _observation_space(self.envs)
        self.action_space = _action_space(self.envs)
        self.render_mode = render_mode
        self._pixels = None

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        obs, info = self.envs.reset(seed=seed, options=options)
        self._pixels = obs["pixels"][0]
        return _first(obs), _first(info)

    def step(self, action):
        batch = np.asarray(action, dtype=np.float32).reshape(1, -1)
        obs, reward, terminated, truncated, info = self.envs.step(batch)
        self._pixels = obs["pixels"][0]
        return _first(obs), float(reward[0]), bool(terminated[0]), bool(truncated[0]), _first(info)

    def render(self):
        return self._pixels

    def close(self):
        self.envs.close()


class IdxVectorEnv(gymnasium.vector.VectorEnv):
    """`idx.make_vec`'s environments as a Gymnasium vector env."""

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.NEXT_STEP}

    def __init__(self, task, num_envs, **kwargs):
        self.envs = make_vec(task, num_envs, **kwargs)
        self.num_envs = num_envs
        self.single_observation_space = _observation_space(self.envs)
        self.single_action_space = _action_space(self.envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)

    def reset(self, *, seed=None, options=None):
        return self.envs.reset(seed=seed, options=options)

    def step(self, actions):
        return self.envs.step(np.asarray(actions, dtype=np.float32))

    def close_extras(self, **kwargs):
        self.envs.close()
