# Two-command quick start: `make demo` and `make test`. Both create .venv on first use.
# TORCH_REQ picks the PyTorch build: the default is the CPU wheel; users with a GPU can pass e.g.
#   make setup TORCH_REQ="torch==2.5.1 --index-url https://download.pytorch.org/whl/cu124"
PYTHON    ?= python3
VENV      ?= .venv
TORCH_REQ ?= torch==2.13.0
EXTRAS    ?= dev
PY        := $(VENV)/bin/python
STAMP     := $(VENV)/.rtdepth-installed
DEMO_OUT  ?= demo_out
PYTEST_ARGS ?=

.PHONY: setup demo test bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet $(TORCH_REQ)
	$(PY) -m pip install --quiet -e ".[$(EXTRAS)]"
	@touch $(STAMP)

demo: setup
	$(VENV)/bin/rtdepth demo --out $(DEMO_OUT)

test: setup
	OMP_NUM_THREADS=1 $(PY) -m pytest -q $(PYTEST_ARGS)

bench: setup
	$(PY) benchmarks/render_speed.py

clean:
	rm -rf $(VENV) $(DEMO_OUT) .pytest_cache
