# The README's commands. Each target sets up what it needs (idempotent, quick once done).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-$(shell cat setup.cfg pyproject.toml | cksum | cut -d' ' -f1)
TORCH_PIN := torch==2.13.0

.PHONY: setup lint test test-slow benchmark benchmark-baselines benchmark-real validate contact-sheet bench-env clean

setup: $(STAMP) .render-ok .open3d-ok

$(STAMP): setup.cfg pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip setuptools wheel
	$(PY) -m pip install -q $(TORCH_PIN)
	$(PY) -m pip install -q -e '.[test,maniskill,open3d,ray]'
	@rm -f $(VENV)/.installed-*
	@touch $@

# SAPIEN needs a Vulkan device; without one, install Mesa >= 24.3 lavapipe (the package's driver installer,
# envs/vulkan_driver.py, which pip users run as articulated-goal-install-vulkan-driver).
.render-ok: $(STAMP)
	@$(PY) -m articulated_goal.envs.render_check \
	  || { $(PY) -m articulated_goal.envs.vulkan_driver && $(PY) -m articulated_goal.envs.render_check; } \
	  || { echo "SAPIEN cannot render on this machine: see the messages above and README 'Rendering'."; exit 1; }
	@touch $@

# Open3D (ISS/FPFH baselines) needs libusb-1.0 from the system.
.open3d-ok: $(STAMP)
	@$(PY) -c "import open3d" 2>/dev/null || { bash scripts/install_open3d_libs.sh && $(PY) -c "import open3d"; }
	@touch $@

# ruff and mypy at the lint extra's pinned versions, beside what setup installs (kept out of setup so that a fresh
# `make test` does not wait for them)
LINT_STAMP := $(VENV)/.lint-installed-$(shell cat setup.cfg | cksum | cut -d' ' -f1)
$(LINT_STAMP): $(STAMP)
	$(PY) -m pip install -q -e '.[lint]'
	@rm -f $(VENV)/.lint-installed-*
	@touch $@

# mypy cannot follow setup.cfg's package_dir (articulated_goal.<pkg> is the top-level folder <pkg>): it checks the
# package through build/typecheck/articulated_goal, symlinks that map the names as package_dir does.
TYPECHECK := build/typecheck
PACKAGE_DIRS := $(shell sed -n 's/^ *articulated_goal\.[a-z_]* = \([a-z_]*\)$$/\1/p' setup.cfg)
lint: $(LINT_STAMP)
	@mkdir -p $(TYPECHECK)/articulated_goal
	@ln -sfn ../../../articulated_goal/__init__.py $(TYPECHECK)/articulated_goal/__init__.py
	@ln -sfn ../../../articulated_goal/py.typed $(TYPECHECK)/articulated_goal/py.typed
	@for d in $(PACKAGE_DIRS); do ln -sfn ../../../$$d $(TYPECHECK)/articulated_goal/$$d; done
	@check=ok; format=ok; types=ok; \
	$(PY) -m ruff check --output-format concise . || check=FAILED; \
	$(PY) -m ruff format --check --output-format concise . || format=FAILED; \
	(cd $(TYPECHECK) && ../../$(PY) -m mypy --config-file ../../pyproject.toml -p articulated_goal) || types=FAILED; \
	echo "make lint: ruff check $$check, ruff format --check $$format, mypy $$types"; \
	test "$$check $$format $$types" = "ok ok ok"

test: setup
	$(PY) -m pytest -q -m "not slow"

test-slow: setup
	$(PY) -m pytest -q -m slow

# The main job: the paper's keypoint policy with the shipped Transporter checkpoint, quick protocol.
benchmark: setup
	$(PY) eval/run_benchmark.py --policy keypoint --workers 2

# The learned baselines on their shipped checkpoints and the random floor, 20 episodes per category (docs/results.md):
# the registry's policies flagged baseline where they are declared (eval/benchmark/registry.py, baselines()).
BASELINES = $(shell $(PY) -c 'from articulated_goal.eval.benchmark.registry import baselines; print(*baselines())')
benchmark-baselines: setup
	@for p in $(BASELINES); do $(PY) eval/run_benchmark.py --policy $$p --episodes-per-category 20 --workers 2 || exit 1; done

# Both benchmarks on real PartNet-Mobility objects (README, "use real PartNet-Mobility objects"): every policy and
# detector on the test splits the tree has; skipped with a message when there is no tree at ASSETS.
ASSETS ?= ../shared/partnet_mobility
EPISODES ?= 5
WORKERS ?= 2
benchmark-real:
	@if [ ! -d "$(ASSETS)" ]; then echo "benchmark-real: no PartNet-Mobility tree at $(ASSETS), skipped (pass ASSETS=DIR; README, 'use real PartNet-Mobility objects')"; \
	else $(MAKE) --no-print-directory setup && $(PY) eval/benchmark/benchmark_real.py --asset-root $(ASSETS) \
	  --episodes-per-category $(EPISODES) --workers $(WORKERS); fi

validate: setup
	$(PY) -m articulated_goal.envs.asset_tools.validate

contact-sheet: setup
	$(PY) -m articulated_goal.envs.asset_tools.contact_sheet

bench-env: setup
	$(PY) eval/speed/bench_env.py

clean:
	rm -rf $(VENV) .render-ok .open3d-ok .pytest_cache .ruff_cache $(TYPECHECK)
