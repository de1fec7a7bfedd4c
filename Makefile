# haptic-glance: the two commands are `make demo` and `make test`; each does all set-up itself
# (.venv with pinned requirements, colcon build of ros_ws) and re-running costs seconds.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
RUN := tools/ros_env.sh

VENV_STAMP := $(VENV)/.requirements.stamp
WS_STAMP := ros_ws/install/.build.stamp
# Files whose change needs a colcon run. Python modules are symlinked (--symlink-install),
# so editing them needs none; setup.py, package.xml, interfaces and data files do.
WS_INPUTS := $(shell find ros_ws/src -type f ! -path '*/__pycache__/*' \
	\( ! -name '*.py' -o -name setup.py -o -path '*/launch/*' \))

.PHONY: demo test build venv lint render dataset models plots reliability clean

demo: build
	$(RUN) haptic_launch demo --record out/bags

test: build
	$(RUN) $(VENV)/bin/python -m pytest

build: $(WS_STAMP)

venv: $(VENV_STAMP)

$(VENV_STAMP): requirements.txt requirements-python.txt tools/make_venv.sh
	tools/make_venv.sh $(PYTHON)
	@touch $@

$(WS_STAMP): $(VENV_STAMP) $(WS_INPUTS) tools/build_ws.sh tools/cmake/ros_wheels_include_fix.cmake
	tools/build_ws.sh
	@touch $@

# Scene and tactile-atlas PNGs (also in docs/images/).
render: build
	MUJOCO_GL=egl $(RUN) haptic_sim_render --out out/render

# The cached 41 x 41 x 4 dataset, recorded through the graph (resumable: rerun after a stop).
DATASET := ros_ws/src/haptic_dataset/data/haptic_glances.h5
dataset: build
	$(RUN) collect_dataset --out $(DATASET) --parts out/haptic_glances.parts

# One HAM per glance count 1..10, learned and random-pose policies, into ham_learning/models/.
# `make models RAY=auto` (or RAY=HEAD:PORT): one Ray task per model on that cluster instead.
models: build
	$(RUN) ham_train --all $(if $(RAY),--ray $(RAY),--jobs 2) --out ros_ws/src/ham_learning/models

# Dataset atlas, learning curves and the policy's glance heat map (docs/).
plots: build
	$(RUN) dataset_atlas --out docs/dataset_atlas.png
	$(RUN) dataset_forces --out docs/dataset_forces.png
	$(RUN) ham_plot --out docs

# The full reliability run (docs/reliability.md): faults injected into every node, every
# interface fuzzed, the adversarial glance set, the 1 kHz force bound; figures in
# out/reliability/. `make test` runs a
# bounded, seeded version of the same tests.
reliability: build
	mkdir -p out/reliability && set -o pipefail && HAPTIC_FULL_RELIABILITY=1 HAPTIC_RELIABILITY_OUT=out/reliability \
		$(RUN) $(VENV)/bin/python -m pytest -s -p no:cacheprovider tests/reliability \
		2>&1 | tee out/reliability.log

lint: venv
	$(VENV)/bin/ruff check .

clean:
	rm -rf ros_ws/build ros_ws/install ros_ws/log
