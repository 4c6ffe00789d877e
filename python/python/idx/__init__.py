"""idx's MuJoCo environments, scripted experts and episode stores, from Python.

    import idx
    envs = idx.make_vec("pick-place", 8, image_size=84, threads=2, seed=0)
    obs, info = envs.reset(seed=0)
    obs, reward, terminated, truncated, info = envs.step(info["expert_action"])

`obs` holds `pixels` (N, H, W, 3) uint8, `state` (N, S) and `goal` (N, C) float32 (the episode's
context); `info` holds `success`, the expert's action for the current observation and the
episode's seed. Episodes autoreset as Gymnasium's vector envs do by default (next-step mode).
`idx.gym` wraps them as Gymnasium environments (`pip install gymnasium`).

Trained models run through idx's own runtime, without JAX:

    policy = idx.Policy("runs/smoke/finetune/id/seed-0")
    actions = policy.act(obs["pixels"])          # (N, action_dim), in [-1, 1]
    features = idx.Encoder("runs/smoke/pretrain/id-n1").encode(obs["pixels"])
"""

import os as _os

from . import _native
from ._native import (
    Encoder,
    Policy,
    Store,
    VecEnv,
    __version__,
    make_vec,
    make_vec_from_config,
    package_dir,
    tasks,
)

# The wheel ships the model assets, graphs and configs in share/; idx finds them from here.
_native._set_package_dir(_os.path.dirname(_os.path.abspath(__file__)))

__all__ = [
    "Encoder",
    "Policy",
    "Store",
    "VecEnv",
    "make_vec",
    "make_vec_from_config",
    "package_dir",
    "tasks",
    "__version__",
]
