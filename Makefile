# monocap developer tasks. The README's two set-up commands are `make install` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin

.PHONY: install browser test test-blender bench accuracy lint clean

install: $(BIN)/monocap
	$(BIN)/monocap models fetch
	@# From the npm registry, only where Node.js exists: the Khronos glTF validator (.glb
	@# export test), three.js (the report's 3D view, MIT) and playwright-core (drives
	@# Debian's chromium in the 3D view's screenshot test; `make browser` installs it).
	@if command -v npm >/dev/null 2>&1; then \
		npm install --silent --no-audit --no-fund --prefix $(VENV)/node \
			gltf-validator@2.0.0-dev.3.10 three@0.187.0 playwright-core@1.66.0; \
	else echo "node/npm not found: no 3D view in reports; the validator and viewer tests will be skipped"; fi

# Debian's Chromium for the report's screenshot test (root, apt); CI runs it first.
browser:
	@command -v chromium >/dev/null 2>&1 || { apt-get update -q && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium; }

$(BIN)/monocap: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $@

lint:
	$(BIN)/ruff check src tests tools bench examples
	$(BIN)/ruff format --check src tests tools bench examples

test: lint
	$(BIN)/python -m pytest -q

# Round trips through real Blender (bpy from PyPI, about 1 GB with its environment), kept
# out of the plain install: its own environment, Python 3.11 as the bpy wheel needs.
BLENDER_VENV ?= .venv-blender
BPY_VERSION  ?= 4.5.17

test-blender: $(BLENDER_VENV)/bin/monocap
	$(BLENDER_VENV)/bin/python -m pytest -q -p no:cacheprovider tests/blender

$(BLENDER_VENV)/bin/monocap: pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' || { \
		echo "make test-blender: bpy $(BPY_VERSION) needs Python 3.11; run with PYTHON=python3.11"; exit 1; }
	$(PYTHON) -m venv $(BLENDER_VENV)
	$(BLENDER_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(BLENDER_VENV)/bin/python -m pip install --quiet 'bpy==$(BPY_VERSION)' -e '.[dev,blender]'
	@touch $@

bench:
	$(BIN)/python -m bench

# docs/accuracy.md and the README's figures: synthetic and unseen CMU sequences, the Pose2Sim
# views, real clips and a labelled photo (about 20 min on 2 idle cores; cached per sequence,
# sections with `python tools/accuracy.py --only pose2sim ...`).
accuracy:
	$(BIN)/python tools/accuracy.py

clean:
	rm -rf $(VENV) $(BLENDER_VENV) build *.egg-info src/*.egg-info .pytest_cache .ruff_cache
