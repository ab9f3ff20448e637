# Two commands on a fresh machine: `make demo` and `make test`. Both set up .venv.
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(VENV)/bin/pip
STAMP  := $(VENV)/.install.stamp
export MLFLOW_DISABLE_TELEMETRY := true

.PHONY: install demo test bench clean

install: $(STAMP)

# Reinstall only when the package metadata changes. torch is pinned to the
# CPU build first: a bare `torch` requirement would pull a multi-GB CUDA build.
$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q torch==2.13.0
	$(PIP) install -q -e '.[dev]'
	touch $(STAMP)

demo: install
	$(VENV)/bin/damperml-demo

test: install
	$(PY) -m pytest -q

bench: install
	$(PY) benchmarks/run_all.py

clean:
	rm -rf outputs multirun figures .pytest_cache
