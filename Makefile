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

# One pytest process per test file, two files at a time, longest first, then the docstring examples
# (tests/run_files.py says why: a single process running the whole suite crashed). PYTEST_ARGS go to every
# pytest, e.g. make test PYTEST_ARGS="-m 'not slow'". Exit status: non-zero if any file failed.
test: setup browser
	$(PY) tests/run_files.py -- $(PYTEST_ARGS)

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
