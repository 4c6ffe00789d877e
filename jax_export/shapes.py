"""The shape sets a config needs exported, read from configs/*.yaml and the sweeps over them.

A shape set is one objective at fixed static shapes. Its key is a canonical string that the Rust side
derives from the same config keys (src/config/graph_plan.rs); the two must agree, which a test checks
for every shipped config.
"""

import dataclasses
import hashlib
import pathlib

import yaml

PRETRAIN_OBJECTIVES = ("id", "bc", "fd_i", "fd_e", "cont")
POLICY_OBJECTIVES = ("finetune_bc", "pixels_aug", "states")
# Frozen ResNet-18s on weights the user brings (objectives/resnet18.py): 512-d features.
BROUGHT_WEIGHTS = ("imagenet", "r3m")
# The device-resident sampler's batch gather (graphs.py): not an objective, no parameters.
GATHER = "gather"
# The pretraining objectives that crop their frames, and those of them that crop two frames (o, o').
CROPPING = ("id", "bc", "fd_i", "cont")
PAIRED = ("id", "fd_i")
CROP_PAD = 8


@dataclasses.dataclass(frozen=True)
class Shape:
    objective: str
    image_size: int  # 0 where the objective sees no pixels
    action_dim: int
    target_dim: int  # 0 where the objective predicts no target
    state_dim: int  # input width of a state-based policy (64 for the finetuning head), else 0
    nstep: int
    batch: int  # training batch
    infer_batch: int  # batch of the encode and act graphs
    heads: int = 1  # independent models trained side by side (vmapped), for sweeps
    frames: int = 0  # observations the device-resident dataset holds (the gather only), else 0
    crop_pad: int = CROP_PAD  # the random crop's edge padding in px (0: no crop)
    shared_crop: bool = False  # one crop for o and o' (the reference's `single_aug`)

    @property
    def key(self) -> str:
        heads = f"-h{self.heads}" if self.heads > 1 else ""
        frames = f"-f{self.frames}" if self.frames > 0 else ""
        crop = ""
        if (self.crop_pad, self.shared_crop) != (CROP_PAD, False):
            crop = f"-c{self.crop_pad}" + ("s" if self.shared_crop else "")
        return (
            f"{self.objective}-px{self.image_size}-a{self.action_dim}-t{self.target_dim}"
            f"-s{self.state_dim}-n{self.nstep}-b{self.batch}-k{self.infer_batch}{heads}{frames}{crop}"
        )

    @property
    def hash(self) -> str:
        return hashlib.sha256(self.key.encode()).hexdigest()[:16]


def shapes_for_config(config: dict) -> list[Shape]:
    env = config["env"]
    pretrain = config.get("pretrain", {})
    finetune = config.get("finetune", {})
    infer = config.get("eval", {}).get("num_envs", 1)
    image, action, target, state = env["image_size"], env["action_dim"], env["target_dim"], env["state_dim"]
    crop = pretrain.get("crop") or {}
    out = []
    for objective in pretrain.get("objectives", []):
        batch = pretrain.get("batch_overrides", {}).get(objective, pretrain["batch_size"])
        # Only objectives that crop carry the crop; only those with two frames can share one.
        pad = crop.get("pad", CROP_PAD) if objective in CROPPING else CROP_PAD
        shared = bool(crop.get("shared", False)) and objective in PAIRED
        for nstep in pretrain.get("nsteps", [1]):
            # Cont sees no action, so its n-step horizon is irrelevant: one graph serves all.
            n = 1 if objective == "cont" else nstep
            out.append(Shape(objective, image, action, target, 0, n, batch, infer, crop_pad=pad, shared_crop=shared))
    frames = pretrain.get("device_frames")
    if frames:
        # One gather per batch layout (horizon, batch size) of the pretraining stages.
        layouts = sorted({(s.nstep, s.batch) for s in out})
        out += [Shape(GATHER, image, action, target, 0, n, b, 0, 1, frames) for n, b in layouts]
    batch = finetune.get("batch_size", 256)
    for representation in finetune.get("representations", []):
        if representation in PRETRAIN_OBJECTIVES + BROUGHT_WEIGHTS:
            width = 512 if representation in BROUGHT_WEIGHTS else 64
            out.append(Shape("finetune_bc", 0, action, 0, width, 1, batch, infer))
            for heads in finetune.get("head_batches", []):
                out.append(Shape("finetune_bc", 0, action, 0, width, 1, batch, infer, heads))
            if representation in BROUGHT_WEIGHTS:
                out.append(Shape("resnet18", image, 0, 0, 0, 1, 0, infer))
        elif representation == "pixels_aug":
            out.append(Shape("pixels_aug", image, action, 0, 0, 1, batch, infer))
        elif representation == "states":
            out.append(Shape("states", 0, action, 0, state, 1, batch, infer))
    probe = config.get("probe")
    if probe and pretrain:
        # The representation probes: 64-d features and the state, regressed each way.
        b = probe["batch_size"]
        if pretrain.get("objectives"):
            out.append(Shape("finetune_bc", 0, 64, 0, 64, 1, b, infer))
            out.append(Shape("finetune_bc", 0, state, 0, 64, 1, b, infer))
            out.append(Shape("states", 0, 64, 0, state, 1, b, infer))
        out.append(Shape("states", 0, state, 0, state, 1, b, infer))
    return out


def shapes_for_configs(paths) -> dict[str, Shape]:
    shapes = {}
    for path in sorted(paths):
        with open(path) as f:
            config = yaml.safe_load(f)
        for shape in shapes_for_config(config):
            shapes[shape.key] = shape
    return dict(sorted(shapes.items()))


def shapes_for_sweeps(paths) -> dict[str, Shape]:
    """The shapes of sweeps/*.yaml's runs: a grid's `nstep` axis sets its bases' pretrain.nsteps
    (src/sweep/grid.rs), its `crop` axis pretrain.crop (one config per value), and
    `representation` narrows pretrain.objectives; the other axes change sizes, steps and seeds,
    not shapes."""
    shapes = {}
    for path in sorted(paths):
        with open(path) as f:
            sweep = yaml.safe_load(f)
        for grid in sweep.get("grids", []):
            for base in grid.get("base", []):
                with open(pathlib.Path(path).parent / base) as f:
                    config = yaml.safe_load(f)
                if "representation" in grid and "pretrain" in config:
                    pretrained = [r for r in grid["representation"] if r in PRETRAIN_OBJECTIVES]
                    config["pretrain"]["objectives"] = pretrained
                if "nstep" in grid and "pretrain" in config:
                    config["pretrain"]["nsteps"] = grid["nstep"]
                if "probe" in grid:
                    config["probe"] = grid["probe"]
                for crop in grid.get("crop", [None]):
                    if crop is not None and "pretrain" in config:
                        config["pretrain"]["crop"] = crop
                    for shape in shapes_for_config(config):
                        shapes[shape.key] = shape
    return dict(sorted(shapes.items()))


# Files that run graphs rather than define them: editing them does not make artifacts stale.
NOT_GRAPH_SOURCES = ("run_exported.py", "convert_weights.py", "state_floor.py")


def source_hash(root: pathlib.Path) -> str:
    """sha256 over the exporter's Python sources, in sorted relative-path order (mirrored in Rust)."""
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py"), key=lambda p: p.relative_to(root).as_posix()):
        if "__pycache__" in path.parts or path.name.startswith("test_") or path.name in NOT_GRAPH_SOURCES:
            continue
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()
