"""`make export`: write artifacts/ with one StableHLO module per graph, and manifest.json.

Usage: idx shapes --configs configs/*.yaml --sweeps sweeps/*.yaml --out shapes.json
       python jax_export/export.py --shapes shapes.json --out artifacts

Every graph is written as `<shape key>/<graph>.<platform>.mlirbc` (the raw module that Rust compiles
through PJRT) and, for the CPU, `<graph>.jaxexport` (the serialized jax.export.Exported, which the
parity test and `idx bench` run through jax). Each file is written atomically, the manifest last.
"""

import argparse
import concurrent.futures
import hashlib
import json
import os
import multiprocessing
import pathlib
import shutil
import sys
import time

import jax
import jaxlib
import jaxlib.mlir.dialects.stablehlo as stablehlo

from graphs import ShapeSet, export
from shapes import NOT_GRAPH_SOURCES, key_hash, load_shapes, shape_json, source_hash

# The graphs' MLIR locations keep the ops' names but no Python source paths: a graph is then the
# same bytes whichever checkout exported it, and the wheel ships no path of the machine that built it.
jax.config.update("jax_traceback_in_locations_limit", 0)

PLATFORMS = ("cpu", "cuda")
MANIFEST_FORMAT = 1
SOURCES = pathlib.Path(__file__).resolve().parent


def write_atomic(path: pathlib.Path, data: bytes):
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_compile_options(out: pathlib.Path) -> dict:
    """jax's own compile options for the CPU, so that Rust compiles exactly as jax.jit does there.

    (Measured: with PJRT's defaults instead, the Rust train step ran ~3% slower than jax's.)
    """
    from jax._src import compiler

    backend = jax.devices("cpu")[0].client
    options = compiler.get_compile_options(num_replicas=1, num_partitions=1, backend=backend)
    write_atomic(out / "compile_options.cpu.pb", options.SerializeAsString())
    return {"cpu": "compile_options.cpu.pb"}


def spec_json(spec):
    name, shape, dtype = spec
    return {"name": name, "shape": list(shape), "dtype": dtype}


def export_shape_set(key: str, shape, out: pathlib.Path) -> dict:
    shape_set = ShapeSet(shape)
    graphs = {}
    for graph in shape_set.graphs():
        files = {}
        for platform in PLATFORMS:
            exported = export(graph, platform)
            module = exported.mlir_module_serialized
            name = f"{key}/{graph.name}.{platform}.mlirbc"
            write_atomic(out / name, module)
            files[platform] = {"file": name, "sha256": hashlib.sha256(module).hexdigest()}
            if platform == "cpu":
                serialized = exported.serialize()
                write_atomic(out / f"{key}/{graph.name}.jaxexport", bytes(serialized))
                files["jax"] = {"file": f"{key}/{graph.name}.jaxexport"}
        graphs[graph.name] = {
            "files": files,
            "inputs": [spec_json(s) for s in graph.inputs],
            "outputs": [spec_json(s) for s in graph.outputs],
            "donated": graph.donated,
            "metrics": graph.metrics,
        }
    return {
        "shape": shape_json(shape),
        "shape_hash": key_hash(key),
        "param_counts": shape_set.param_counts(),
        "num_params": len(shape_set.param_specs),
        "num_state": len(shape_set.state_specs),
        "batch": [spec_json(s) for s in shape_set.batch_specs],
        "graphs": graphs,
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shapes", required=True, type=pathlib.Path, help="what `idx shapes` wrote")
    parser.add_argument("--out", default="artifacts", type=pathlib.Path)
    parser.add_argument("--jobs", default=1, type=int, help="shape sets exported in parallel")
    args = parser.parse_args()

    shapes, plan = load_shapes(args.shapes)
    if not shapes:
        sys.exit(f"export: {args.shapes} names no shape sets")
    manifest = {
        "format": MANIFEST_FORMAT,
        "jax_version": jax.__version__,
        "jaxlib_version": jaxlib.__version__,
        "stablehlo_version": stablehlo.get_current_version(),
        "source_hash": source_hash(SOURCES),
        "unhashed_sources": list(NOT_GRAPH_SOURCES),
        "configs": plan["configs"],
        "sweeps": plan["sweeps"],
        "compile_options": write_compile_options(args.out),
        "shape_sets": {},
    }
    start = time.time()
    # jax is not fork-safe: workers are spawned, each exporting whole shape sets.
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max(args.jobs, 1), mp_context=context) as pool:
        futures = {key: pool.submit(export_shape_set, key, shape, args.out) for key, shape in shapes.items()}
        for index, (key, future) in enumerate(futures.items()):
            manifest["shape_sets"][key] = future.result()
            print(f"[{index + 1}/{len(shapes)}] {key} ({time.time() - start:.0f} s)", flush=True)
    write_atomic(args.out / "manifest.json", json.dumps(manifest, indent=1).encode())
    for stale in args.out.iterdir():
        if stale.is_dir() and stale.name not in shapes:
            shutil.rmtree(stale)
    print(f"export: wrote {len(shapes)} shape sets to {args.out}/manifest.json")


if __name__ == "__main__":
    main()
