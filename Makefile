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

.PHONY: setup browser demo test bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet $(TORCH_REQ)
	$(PY) -m pip install --quiet -e ".[$(EXTRAS)]"
	@touch $(STAMP)

demo: setup
	$(VENV)/bin/rtdepth demo --out $(DEMO_OUT)

# One pytest process per test file, then the docstring examples: a single process running the whole suite
# was killed by SIGSEGV about four minutes in, in different tests each time (torch.compile's and the DDP test's
# child processes), with no fault trace; no file crashes on its own. Exit status: non-zero if any file failed.
test: setup browser
	@failed=""; for f in tests/test_*.py src/rtdepth; do \
	  OMP_NUM_THREADS=1 $(PY) -m pytest -q -p no:cacheprovider $(PYTEST_ARGS) $$f || failed="$$failed $$f"; \
	done; \
	if [ -n "$$failed" ]; then echo "test files that failed:$$failed"; exit 1; fi

# The page's tests drive Debian's headless Chromium (Playwright cannot download its own browser offline):
# install it when missing and this is root with apt-get; otherwise say why tests/test_serve_browser.py skips.
browser:
	@if [ -n "$$RTDEPTH_CHROMIUM" ] || command -v chromium >/dev/null 2>&1 || [ -x /usr/bin/chromium ]; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "installing Debian's chromium for the browser tests"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) || \
	  echo "warning: apt-get could not install chromium: the browser tests will skip"; \
	else \
	  echo "note: chromium is not installed and installing it needs root and apt-get:" \
	       "the browser tests (tests/test_serve_browser.py) will skip"; \
	fi

bench: setup
	$(PY) benchmarks/render_speed.py

clean:
	rm -rf $(VENV) $(DEMO_OUT) .pytest_cache
