"""One module per objective. Each defines the same small interface, read by graphs.py:

- `batch_spec(shape)`: the batch inputs as (name, shape, dtype);
- `init(key, shape)`: the parameters, one entry per sub-network;
- `loss(params, batch, key, train, shape)`: (total loss, metrics); `train` turns on dropout and crops;
- `encode(params, pixels)` for pretraining objectives, or `obs_spec(shape)` and `act(params, obs, shape)`
  for policies;
- or `FROZEN = True`, `init` and `encode` only, for an encoder whose weights the user brings.
"""

from . import behavior_cloning, contrastive, finetune_bc, forward_explicit, forward_implicit
from . import inverse_dynamics, pixels_aug, resnet18, states

BY_NAME = {
    "id": inverse_dynamics,
    "bc": behavior_cloning,
    "fd_i": forward_implicit,
    "fd_e": forward_explicit,
    "cont": contrastive,
    "finetune_bc": finetune_bc,
    "pixels_aug": pixels_aug,
    "states": states,
    "resnet18": resnet18,
}
