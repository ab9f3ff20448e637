# Two commands on a fresh machine: `make demo` and `make test`. Both set up .venv.
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(VENV)/bin/pip
STAMP  := $(VENV)/.install.stamp
export MLFLOW_DISABLE_TELEMETRY := true

.PHONY: install demo test bench repro params clean lab

install: $(STAMP)

# Reinstall only when the package metadata changes. torch is pinned to the CPU build first:
# a bare `torch` requirement would pull a multi-GB CUDA build. The notebooks run on the
# venv's own kernel, registered inside the venv (--sys-prefix).
$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q torch==2.13.0
	$(PIP) install -q -e '.[dev]'
	$(PY) -m ipykernel install --sys-prefix --name python3 > /dev/null
	touch $(STAMP)

demo: install
	$(VENV)/bin/damperml-demo

# The suite on every core (pytest-xdist): each test runs in one worker process, as alone.
test: install
	$(PY) -m pytest -q -n auto

# JupyterLab on notebooks/ (the optional extra `notebooks`, installed into .venv once; in a
# container running as root JupyterLab wants --allow-root).
lab: install $(VENV)/.notebooks.stamp
	$(VENV)/bin/jupyter lab --notebook-dir=notebooks $(if $(filter 0,$(shell id -u)),--allow-root)

$(VENV)/.notebooks.stamp: pyproject.toml
	$(PIP) install -q -e '.[dev,notebooks]'
	touch $@

bench: install
	$(PY) benchmarks/run_all.py

# The DVC pipeline (simulate -> features -> train -> evaluate); DVC runs the stage commands
# with the caller's PATH, so the venv's console scripts go first.
repro: install
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" $(VENV)/bin/dvc repro

clean:
	rm -rf outputs multirun figures .pytest_cache

# Recompose params.yaml (what the DVC stages run on) after editing conf/; tests/test_dvc.py
# fails while the two disagree.
params: install
	env -u DAMPERML_ROOT $(PY) -c "import os; from dvc.utils.hydra import compose_and_dump as c; c('params.yaml', os.path.abspath('conf'), None, 'config', '.', [])"
