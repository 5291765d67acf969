# Two entry points for a fresh machine: `make demo` (the main job) and `make test` (the test suite).
# Both create the Python 3.12 venv and install what is missing, Debian packages for headless rendering included.
SHELL := /bin/bash
# The first Python 3.12 that really runs (a pyenv shim can exist without the version being selected).
PYTHON312 ?= $(shell for p in $$(ls -d $${PYENV_ROOT:-$$HOME/.pyenv}/versions/3.12*/bin/python3.12 2>/dev/null) \
  $$(command -v python3.12) /usr/bin/python3.12 /usr/local/bin/python3.12; do \
  "$$p" -c 'import sys; assert sys.version_info[:2] == (3, 12)' 2>/dev/null && { echo "$$p"; break; }; done)
VENV := .venv
PY := $(VENV)/bin/python
# Headless MuJoCo: EGL (Mesa) first, OSMesa as fallback; FFmpeg libs let torchcodec decode the dataset videos;
# g++ builds the C++ pixel kernel (policies/gcvrl_tdmpc/csrc).
APT_PACKAGES := libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libgles2 libosmesa6 ffmpeg g++
# 2 cores: one intra-op thread per process avoids the thread contention measured in LeRobot's TD-MPC (35x slower).
export OMP_NUM_THREADS ?= 1
export MKL_NUM_THREADS ?= 1
export MUJOCO_GL ?= egl
export HF_HUB_OFFLINE ?= 1
export TOKENIZERS_PARALLELISM := false

.PHONY: setup system-deps demo render test test-all bench clean

setup: system-deps $(VENV)/.installed

# Set-up steps print one line each; the full output goes to $(VENV)/setup-<step>.log, whose tail is shown on failure.
# Usage in a recipe: @$(LOGGED) <step> "<what>" <command...>
LOGGED = logged() { step=$$1; what=$$2; shift 2; mkdir -p $(VENV); log=$(VENV)/setup-$$step.log; t0=$$SECONDS; \
  printf 'setup: %s ... ' "$$what"; \
  if "$$@" >"$$log" 2>&1; then echo "done in $$((SECONDS - t0)) s (log: $$log)"; \
  else rc=$$?; echo "FAILED (exit $$rc); last lines of $$log:"; tail -n 25 "$$log"; exit $$rc; fi; }; logged

system-deps:
	@missing=$$(for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $(LOGGED) apt "installing Debian packages $$(echo $$missing)" bash -c "$$SUDO apt-get update && \
	    DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y --no-install-recommends $$(echo $$missing)"; \
	fi

$(VENV)/.installed: pyproject.toml
	@test -n "$(PYTHON312)" || { echo "Python 3.12 not found: install it (e.g. pyenv install 3.12) or pass PYTHON312=/path/to/python3.12"; exit 1; }
	@$(LOGGED) pip "installing Python packages into $(VENV) (pip install -e '.[test]')" bash -c \
	  'set -e; test -x $(PY) || $(PYTHON312) -m venv $(VENV); $(PY) -m pip install --upgrade pip; \
	   $(PY) -m pip install -e ".[test]"'
	@# Not fatal: without a compiler the PyTorch path runs (same numbers, slower frame stacking).
	@printf 'setup: building the C++ pixel kernel (once per machine) ... '; t0=$$SECONDS; \
	  if $(PY) -c 'from lerobot_gcvrl.policies.gcvrl_tdmpc import pixel_kernel as k; import sys; sys.exit(k.load() is None)' \
	    >$(VENV)/setup-kernel.log 2>&1; then echo "done in $$((SECONDS - t0)) s"; \
	  else echo "FAILED, the PyTorch path will be used (log: $(VENV)/setup-kernel.log)"; fi
	@touch $@

# Main job. First the shipped door policy (policies/door_d_balanced, configuration (d) trained at CPU scale) on
# held-out seeds, with 224 px success videos (policy view | goal image); then, as before, a short real run of (d)
# on door (BC pre-training, VIP + sparse rewards, balanced sampling) at CPU scale, ending with eval videos and a
# learning-curve PNG, after training the in-domain VIP encoder on the shipped door demos (a few minutes on 2 cores).
SHIPPED_POLICY ?= policies/door_d_balanced
SHIPPED_OUT ?= outputs/demo/shipped_door_d_balanced
SHIPPED_EPISODES ?= 20
DEMO_OUT ?= outputs/demo/door_d_balanced
DEMO_STEPS ?= 1000
demo: setup
	@$(PY) -m lerobot_gcvrl.scripts.demo_report shipped --policy $(SHIPPED_POLICY) --out $(SHIPPED_OUT) \
	  --episodes $(SHIPPED_EPISODES) --video-size 224
	@$(MAKE) --no-print-directory outputs/vip/door/model.safetensors
	rm -rf $(DEMO_OUT)
	$(VENV)/bin/lerobot-gcvrl-train --config_path configs/door/d_balanced_cpu.json --output_dir $(DEMO_OUT) \
	  --online.agent_steps=$(DEMO_STEPS) --online.eval_freq=500 --online.eval_episodes=5
	@$(PY) -m lerobot_gcvrl.scripts.demo_report summary --shipped-out $(SHIPPED_OUT) --train-out $(DEMO_OUT)

outputs/vip/door/model.safetensors: | setup
	$(VENV)/bin/lerobot-gcvrl-train-vip --dataset datasets/gcvrl_adroit_door --repo-id lerobot_gcvrl/gcvrl_adroit_door \
	  --synthetic-door 16 --append-goal 5 --steps 250 --output-dir outputs/vip/door

# Random-policy episodes of each task (mp4 of the policy view beside the goal image + the goal PNG).
render: setup
	$(PY) -m lerobot_gcvrl.scripts.render_episodes --output-dir outputs/render

# pytest-xdist workers, each with one intra-op thread (OMP_NUM_THREADS above): 2 on a 2-core machine; loadgroup
# hands tests out one by one, except that a module marked xdist_group stays on one worker (its module fixtures
# are built once). `make test`: the fast suite, the slow-marked long CLI runs deselected (pyproject's addopts);
# `make test-all`: every test.
# PYTEST_ARGS: more pytest options, e.g. `make test PYTEST_ARGS=--durations=30`.
PYTEST_WORKERS ?= 2
PYTEST_ARGS ?=
PYTEST = $(PY) -m pytest -q -n $(PYTEST_WORKERS) --dist loadgroup $(PYTEST_ARGS)
# pytest's exit code 5 (no tests collected) fails the suite too.
NO_TESTS_FAIL = rc=$$?; if [ $$rc -eq 5 ]; then echo "pytest collected no tests: failing the suite" >&2; exit 1; fi; exit $$rc

test: setup
	@$(PYTEST); $(NO_TESTS_FAIL)

test-all: setup
	@$(PYTEST) -m "slow or not slow"; $(NO_TESTS_FAIL)

bench: setup
	$(PY) benchmarks/bench_env.py

clean:
	rm -rf $(VENV) outputs .pytest_cache
