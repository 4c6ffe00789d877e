# idx: two commands set up a fresh Debian machine (as root) and do everything else:
#   make demo   # installs, exports, builds, then runs configs/demo.yaml end to end (point mass)
#   make test   # installs, exports, builds, then runs every test and lint
# Each step is idempotent: stamps and file dependencies skip work that is already done.

SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
STAMPS := .stamps
IDX := target/release/idx
EXPORT_SOURCES := $(shell find jax_export -name '*.py' -not -path '*/__pycache__/*')
# EXTRA_CONFIGS: configs of your own whose shape sets `make export` exports as well.
CONFIGS := $(wildcard configs/*.yaml) $(EXTRA_CONFIGS)
SWEEPS := $(wildcard sweeps/*.yaml)
RUST_SOURCES := $(shell find src -name '*.rs') Cargo.toml Cargo.lock
PJRT_HEADER = $(VENV)/lib/python3*/site-packages/xla_plugins/xla_cpu_pjrt/include/pjrt_c_api.h
JOBS ?= $(shell nproc)

.PHONY: setup setup-cuda oracle-venv reference-venv oracle export build wheel python demo test lint fuzz chaos bench gpu-check gpu-paper-cell demonstrator-table frames reference-frames sweep-report paper-smoke bindings clean

DEPS := .deps
MUJOCO_LIB := $(DEPS)/mujoco/lib
ASSETS := $(DEPS)/assets
APT_PACKAGES := python3 python3-venv python3-pip libegl1 libegl-mesa0 libgl1-mesa-dri libglvnd0 libgl1 \
  pkg-config libfontconfig1-dev libfreetype-dev fonts-dejavu-core ffmpeg chromium binutils libhdf5-dev

setup: $(STAMPS)/apt $(STAMPS)/venv $(STAMPS)/mujoco

# Debian packages: Python's venv for the exporter, EGL with Mesa's llvmpipe for headless MuJoCo
# rendering, fontconfig, FreeType and a font for `idx report`'s figures (plotters), ffmpeg for
# rollout videos and LeRobot datasets, Chromium for the report page's browser test, binutils (strip,
# readelf) for the wheel, and libhdf5 for robomimic datasets; the Rust toolchain comes with the
# machine.
$(STAMPS)/apt: Makefile
	@mkdir -p $(STAMPS)
	@missing=$$(for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q $$missing; \
	fi
	@touch $@

# The MuJoCo library (mujoco-rs 7.0.0 needs exactly 3.17.0) and the model assets, taken from the
# PyPI wheels, so that set-up needs only the package registries.
$(STAMPS)/mujoco: $(STAMPS)/venv
	@mkdir -p $(DEPS)/wheels $(MUJOCO_LIB) $(ASSETS)
	$(PY) -m pip download -q --disable-pip-version-check --no-deps -d $(DEPS)/wheels mujoco==3.17.0 dm_control==1.0.52 metaworld==3.1.1 gymnasium_robotics==1.4.2
	$(PY) -c 'import glob, zipfile; zipfile.ZipFile(glob.glob("$(DEPS)/wheels/mujoco-3.17.0-*.whl")[0]).extract("mujoco/libmujoco.so.3.17.0", "$(DEPS)")'
	mv $(DEPS)/mujoco/libmujoco.so.3.17.0 $(MUJOCO_LIB)/
	ln -sf libmujoco.so.3.17.0 $(MUJOCO_LIB)/libmujoco.so
	$(PY) -c 'import glob, zipfile; z = zipfile.ZipFile(glob.glob("$(DEPS)/wheels/dm_control-1.0.52-*.whl")[0]); \
	  [z.extract(n, "$(ASSETS)") for n in z.namelist() if n == "dm_control/suite/point_mass.xml" or n.startswith("dm_control/suite/common/")]'
	$(PY) -c 'import glob, zipfile; z = zipfile.ZipFile(glob.glob("$(DEPS)/wheels/metaworld-3.1.1-*.whl")[0]); \
	  [z.extract(n, "$(ASSETS)") for n in z.namelist() if n.startswith("metaworld/assets/")]'
	$(PY) -c 'import glob, zipfile; z = zipfile.ZipFile(glob.glob("$(DEPS)/wheels/gymnasium_robotics-1.4.2-*.whl")[0]); \
	  [z.extract(n, "$(ASSETS)") for n in z.namelist() if n.startswith("gymnasium_robotics/envs/assets/kitchen_franka/")]'
	@touch $@

# The pinned Python environment: jax, the exporter's libraries and the CPU PJRT plugin.
$(STAMPS)/venv: jax_export/requirements.txt $(STAMPS)/apt
	@mkdir -p $(STAMPS)
	@test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -r jax_export/requirements.txt
	@touch $@

# The metaworld oracle (tests/metaworld_oracle.rs): metaworld 3.1.1 as published, in a venv of its
# own because it pins mujoco 3.3.0, and the same venv with MuJoCo 3.17.0, the library idx links.
ORACLE_VENV := $(DEPS)/oracle-venv
oracle-venv: $(STAMPS)/oracle
$(STAMPS)/oracle: tests/oracle/requirements.txt $(STAMPS)/apt
	@mkdir -p $(STAMPS)
	@test -x $(ORACLE_VENV)/bin/python || python3 -m venv $(ORACLE_VENV)
	$(ORACLE_VENV)/bin/python -m pip install -q --disable-pip-version-check -r tests/oracle/requirements.txt
	@test -x $(ORACLE_VENV)-mujoco317/bin/python || python3 -m venv $(ORACLE_VENV)-mujoco317
	$(ORACLE_VENV)-mujoco317/bin/python -m pip install -q --disable-pip-version-check -r tests/oracle/requirements.txt
	$(ORACLE_VENV)-mujoco317/bin/python -m pip install -q --disable-pip-version-check --no-deps mujoco==3.17.0
	@touch $@

# `idx compare-reference` (docs/compare-reference.md): a venv that imports the reference
# implementation's own modules (a checkout the user clones), with idx's wheel for the env comparison.
REFERENCE_VENV := $(DEPS)/reference-venv
reference-venv: $(STAMPS)/reference
$(STAMPS)/reference: tests/reference/requirements.txt $(STAMPS)/python
	@test -x $(REFERENCE_VENV)/bin/python || python3 -m venv $(REFERENCE_VENV)
	$(REFERENCE_VENV)/bin/python -m pip install -q --disable-pip-version-check -r tests/reference/requirements.txt
	$(REFERENCE_VENV)/bin/python -m pip install -q --disable-pip-version-check --force-reinstall --no-deps $(WHEEL)
	@touch $@

# The fidelity table of docs/metaworld.md: 100 seeded expert episodes per task on each side.
oracle: setup $(STAMPS)/oracle build
	IDX_ORACLE_EPISODES=100 cargo test --release --locked --test metaworld_oracle -- --nocapture

# Every paper config end to end at its shapes, shortened (scripts/paper-smoke): one line per config
# with its wall time and peak RSS. Its runs add the ImageNet and R3M baselines (on random weights of
# the real layout), so their shape sets are exported, with the configs' own, into a directory of
# their own.
PAPER_CONFIGS := $(addprefix configs/,point_mass.yaml pick_place.yaml door.yaml metaworld_ml45.yaml \
  metaworld_r3m.yaml kitchen.yaml kitchen_relay.yaml)
PAPER_ARTIFACTS := artifacts-paper
# (The weights' path does not change a shape; scripts/paper-smoke gives the real one.)
PAPER_SETS := --set 'finetune.representations=[id, bc, fd_i, fd_e, cont, pixels_aug, states, imagenet, r3m]' \
  --set 'finetune.weights={imagenet: weights.safetensors, r3m: weights.safetensors}'
$(PAPER_ARTIFACTS)/shapes.json: $(IDX) $(PAPER_CONFIGS)
	$(call shapes_json,$@,$(PAPER_CONFIGS),,$(PAPER_SETS))

$(PAPER_ARTIFACTS)/manifest.json: $(EXPORT_SOURCES) $(PAPER_ARTIFACTS)/shapes.json $(STAMPS)/venv
	$(PY) jax_export/export.py --shapes $(PAPER_ARTIFACTS)/shapes.json --out $(PAPER_ARTIFACTS) --jobs $(JOBS)

paper-smoke: setup $(PAPER_ARTIFACTS)/manifest.json build
	ARTIFACTS=$(PAPER_ARTIFACTS) scripts/paper-smoke

# The kitchen demonstrator's table (docs/kitchen.md): 20 seeded episodes on each of the 24 contexts;
# fails below 470 of 480 with all four subtasks done.
demonstrator-table: setup build
	cargo test --release --locked --test kitchen demonstrator_table -- --ignored --nocapture

# The example frames of docs/frames/ (examples/frames.rs): one PNG per Meta-World task, which
# tests/metaworld_env.rs then requires value for value, and the kitchen's.
frames: setup
	cargo run --release --locked --example frames

# The frame-difference table of docs/deviations.md: each env's frames drawn by idx (its fast
# settings and render.mujoco_defaults) against the same inputs drawn by the Python bindings'
# mujoco.Renderer at MuJoCo's defaults (examples/reference_frames.rs, tests/oracle/reference_frames.py).
REFERENCE_FRAMES := target/reference-frames
reference-frames: setup $(STAMPS)/oracle
	cargo run --release --locked --example reference_frames -- $(REFERENCE_FRAMES)
	MUJOCO_GL=egl $(ORACLE_VENV)-mujoco317/bin/python tests/oracle/reference_frames.py $(REFERENCE_FRAMES) \
	  --json $(REFERENCE_FRAMES)/table.json

# The example report of docs/sweep_report/: `sweeps/smoke.yaml` (the sweep test's grid) swept
# afresh, then `idx report` over it. At its size the numbers say nothing about the methods. The
# page itself links the sweep's runs and videos, so it stays beside them; docs/ gets the figures,
# tables, results.csv and the page's screenshot in headless Chromium.
SWEEP_REPORT_RUNS := runs/sweep-report
sweep-report: setup export build
	rm -rf $(SWEEP_REPORT_RUNS) docs/sweep_report
	$(IDX) sweep sweeps/smoke.yaml --out $(SWEEP_REPORT_RUNS) --workers 2
	$(IDX) report $(SWEEP_REPORT_RUNS)
	mkdir -p docs/sweep_report
	cp $(SWEEP_REPORT_RUNS)/report/*.png $(SWEEP_REPORT_RUNS)/report/*.svg $(SWEEP_REPORT_RUNS)/report/report.md \
	  $(SWEEP_REPORT_RUNS)/report/results.csv docs/sweep_report/
	chromium --headless --no-sandbox --disable-gpu --disable-dev-shm-usage --hide-scrollbars \
	  --window-size=1366,2400 --screenshot=docs/report_page.png file://$(CURDIR)/$(SWEEP_REPORT_RUNS)/report/index.html

# The CUDA plugin and the CUDA libraries it loads at run time, for `--device cuda` on an NVIDIA GPU.
setup-cuda: setup
	$(PY) -m pip install -q --disable-pip-version-check jax-cuda12-pjrt==0.8.1 "jax-cuda12-plugin[with-cuda]==0.8.1"

export: artifacts/manifest.json

# `idx shapes` derives the shape sets from the configs and sweeps (the one place that does); the file
# is replaced only when its content changes, so a rebuilt idx re-exports nothing by itself.
define shapes_json
	@mkdir -p $(dir $(1))
	$(IDX) shapes --configs $(2) $(if $(3),--sweeps $(3)) $(4) --out $(1).new
	@if cmp -s $(1).new $(1); then rm $(1).new; else mv $(1).new $(1); fi
endef

artifacts/shapes.json: $(IDX) $(CONFIGS) $(SWEEPS)
	$(call shapes_json,$@,$(CONFIGS),$(SWEEPS))

artifacts/manifest.json: $(EXPORT_SOURCES) artifacts/shapes.json $(STAMPS)/venv
	$(PY) jax_export/export.py --shapes artifacts/shapes.json --out artifacts --jobs $(JOBS)

build: $(IDX)

$(IDX): $(RUST_SOURCES) $(STAMPS)/mujoco
	cargo build --release --locked

# The `idx` wheel (docs/install.md): maturin builds the Python package (python/, pyo3, abi3), then
# scripts/wheel adds the CLI, the model assets and their licences, the exported graphs of configs/
# and sweeps/, the configs and the exporter, and auditwheel makes it a manylinux wheel with
# libmujoco in idx.libs/ ($ORIGIN-relative RUNPATHs). `make python` installs it into .venv.
PYTHON_SOURCES := $(shell find python/src python/python -name '*.rs' -o -name '*.py') python/Cargo.toml python/pyproject.toml
WHEEL_DIR := target/wheels/dist
WHEEL = $(wildcard $(WHEEL_DIR)/idx-0.1.0-cp311-abi3-*.whl)
wheel: $(STAMPS)/wheel
$(STAMPS)/wheel: $(PYTHON_SOURCES) $(RUST_SOURCES) $(IDX) python/requirements.txt scripts/wheel artifacts/manifest.json \
  $(CONFIGS) $(SWEEPS) $(EXPORT_SOURCES) $(STAMPS)/mujoco
	$(PY) -m pip install -q --disable-pip-version-check -r python/requirements.txt
	rm -rf target/wheels/plain
	cd python && ../$(VENV)/bin/maturin build --release --locked --auditwheel skip -o ../target/wheels/plain
	PATH=$(CURDIR)/$(VENV)/bin:$$PATH $(PY) scripts/wheel --python-wheel target/wheels/plain/idx-0.1.0-cp311-abi3-linux_x86_64.whl \
	  --binary $(IDX) --deps $(DEPS) --artifacts artifacts --commit "$$(git rev-parse HEAD 2>/dev/null)" --out $(WHEEL_DIR)
	@touch $@

python: $(STAMPS)/python
$(STAMPS)/python: $(STAMPS)/wheel
	$(PY) -m pip install -q --disable-pip-version-check --force-reinstall --no-deps $(WHEEL)
	@touch $@

# The demo exports only the shape sets configs/demo.yaml needs, into a directory of its own, so a
# first run does not wait for all of `make export`.
DEMO_ARTIFACTS := artifacts-demo
$(DEMO_ARTIFACTS)/shapes.json: $(IDX) configs/demo.yaml
	$(call shapes_json,$@,configs/demo.yaml,)

$(DEMO_ARTIFACTS)/manifest.json: $(EXPORT_SOURCES) $(DEMO_ARTIFACTS)/shapes.json $(STAMPS)/venv
	$(PY) jax_export/export.py --shapes $(DEMO_ARTIFACTS)/shapes.json --out $(DEMO_ARTIFACTS) --jobs $(JOBS)

demo: setup $(DEMO_ARTIFACTS)/manifest.json build
	$(IDX) run configs/demo.yaml --out runs/demo --artifacts $(DEMO_ARTIFACTS)
	@echo
	@echo "What these numbers mean: this is the pipeline at a CPU-sized scale (100 episodes, 250 ID steps"
	@echo "at 48 px), not the paper's (1,000 episodes, 100k steps at 84 px, 5 seeds x 100 rollouts). At 250"
	@echo "steps ID's encoder is barely trained and 2 seeds x 20 rollouts are noisy, so the order of ID and"
	@echo "Pixels+Aug here says nothing about the method. docs/results/point_mass_steps.md follows ID, BC,"
	@echo "Pixels+Aug and States as pretraining grows on 1,000 episodes, with the loss floor the data allows"
	@echo "and crop ablations; configs/point_mass.yaml is the paper-scale run (GPU)."

test: setup $(STAMPS)/oracle export build python
	$(PY) -m pytest -q jax_export tests/python
	cargo test --release --locked
	$(MAKE) lint

# Fuzzing one reader of outside bytes (src/fuzz/targets.rs lists them) for SECONDS: coverage-guided,
# libFuzzer with AddressSanitizer through cargo-fuzz, where a nightly toolchain and cargo-fuzz are
# installed; otherwise tests/fuzz.rs's seeded mutation engine, with a fresh seed. `make test` runs
# every reader for a few thousand inputs. Inputs that break a rule land in fuzz/artifacts/reader/
# (libFuzzer) or target/tmp/fuzz-failures/ (the stable engine).
READER ?= store-shapes
SECONDS ?= 60
fuzz: $(STAMPS)/mujoco export
	@if cargo +nightly fuzz --version >/dev/null 2>&1; then \
	  mkdir -p fuzz/corpus/$(READER); \
	  IDX_FUZZ_READER=$(READER) IDX_FUZZ_CORPUS=fuzz/corpus/$(READER) cargo +nightly fuzz run reader \
	    fuzz/corpus/$(READER) -- -max_total_time=$(SECONDS) -rss_limit_mb=4096 -timeout=10; \
	else \
	  echo "no nightly cargo-fuzz: the stable mutation engine instead (not coverage-guided)"; \
	  IDX_FUZZ_READER=$(READER) IDX_FUZZ_SECONDS=$(SECONDS) IDX_FUZZ_SEED=$$(date +%s) \
	    cargo test --release --locked --test fuzz every_reader -- --nocapture; \
	fi

# Random SIGKILLs of idx generate, idx run and a 2-worker idx sweep, each resumed and compared
# byte for byte with an uninterrupted run (tests/chaos.rs); `make test` makes 2 kills of each.
KILLS ?= 10
CHAOS_SEED ?= $(shell date +%s)
chaos: $(STAMPS)/mujoco export build
	IDX_CHAOS_KILLS=$(KILLS) IDX_CHAOS_SEED=$(CHAOS_SEED) cargo test --release --locked --test chaos -- --nocapture

lint: $(STAMPS)/mujoco
	scripts/check-wording
	cargo fmt --all -- --check
	cargo clippy --release --locked --workspace --all-targets -- -D warnings

# The GPU's checks in one command (scripts/gpu-check; about 10 minutes on one GPU). It stops at
# `idx doctor --device cuda`, with the fix, where there is no GPU or CUDA plugin.
gpu-check: export build
	scripts/gpu-check

# The paper's point-mass cell on one GPU: ID for as many of its 100k steps as fit 8 minutes, beside
# Pixels+Aug and States, with the paper's numbers (scripts/gpu-paper-cell; pass CELL_ARGS='--minutes 20').
gpu-paper-cell: export build python
	scripts/gpu-paper-cell $(CELL_ARGS)

# Rust/JAX train-step ratio for ID at 84 px, batch 256 (configs/point_mass.yaml).
bench: setup export build
	$(IDX) bench train-step --objective id --config configs/point_mass.yaml

# Regenerate the committed PJRT bindings (needs libclang-dev and `cargo install bindgen-cli`).
bindings: $(STAMPS)/venv
	bindgen $(PJRT_HEADER) --allowlist-type 'PJRT_.*' --allowlist-var 'PJRT_.*' \
	  --allowlist-function GetPjrtApi --no-layout-tests --no-doc-comments --default-enum-style rust \
	  --raw-line '// Generated once by bindgen 0.73.2 from pjrt_c_api.h (PJRT C API 0.81) of xla-cpu-pjrt==0.0.1.' \
	  --raw-line '// Regenerate with `make bindings`; builds never run bindgen, so they need no libclang.' \
	  --raw-line '#![allow(non_camel_case_types, non_snake_case, non_upper_case_globals, dead_code, clippy::all)]' \
	  -o src/runtime/ffi.rs -- -I$$(dirname $(PJRT_HEADER))

clean:
	rm -rf artifacts target $(STAMPS) $(DEPS)
