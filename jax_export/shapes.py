"""The shape sets to export, as `idx shapes` derives them from configs and sweeps.

A shape set is one objective at fixed static shapes. Rust derives the list and each set's key from
the configs (src/config/graph_plan.rs) and writes it as JSON (`idx shapes --configs ... --sweeps ...
--out FILE`); the exporter reads that file (`load_shapes`) rather than deriving it again, so a
config key that changes a graph is interpreted in one place.
"""

import dataclasses
import hashlib
import json
import pathlib

from augment import CROP_PAD

# The device-resident sampler's batch gather (graphs.py): not an objective, no parameters.
GATHER = "gather"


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


def load_shapes(path) -> tuple[dict[str, Shape], dict]:
    """The shape sets of an `idx shapes` file, by key in key order, and the whole file."""
    with open(path) as f:
        plan = json.load(f)
    fields = {f.name for f in dataclasses.fields(Shape)}
    shapes = {}
    for key, spec in plan["shape_sets"].items():
        unknown = set(spec) - fields
        if unknown:
            raise SystemExit(f"{path}: shape set {key} has fields {sorted(unknown)} this exporter lacks")
        shapes[key] = Shape(**spec)
    return dict(sorted(shapes.items())), plan


def key_hash(key: str) -> str:
    """The manifest's `shape_hash`: the first 16 hex digits of the key's sha256."""
    return hashlib.sha256(key.encode()).hexdigest()[:16]


# Files that run graphs rather than define them: editing them does not make artifacts stale. The
# manifest records the list (`unhashed_sources`) for Rust's staleness check.
NOT_GRAPH_SOURCES = (
    "run_exported.py",
    "convert_weights.py",
    "state_floor.py",
    "compare_reference.py",
    "reference_learners.py",
    "reference_env.py",
    "reference_training.py",
)


def source_hash(root: pathlib.Path) -> str:
    """sha256 over the exporter's Python sources, in sorted relative-path order (src/artifacts.rs
    hashes the same bytes)."""
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py"), key=lambda p: p.relative_to(root).as_posix()):
        if "__pycache__" in path.parts or path.name.startswith("test_") or path.name in NOT_GRAPH_SOURCES:
            continue
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()
