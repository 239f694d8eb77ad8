# ubfmpc — every target creates .venv and installs the package itself on a fresh machine.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
JOBS   ?= 2

.PHONY: run test check lint type bench paper docs-figures clean

$(STAMP): pyproject.toml
	@echo "ubfmpc setup: creating the virtual environment $(VENV) (about 2 minutes the first time)"
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@echo "ubfmpc setup: upgrading pip"
	$(PY) -m pip install --quiet --upgrade pip
	@echo "ubfmpc setup: installing ubfmpc and its dependencies (numpy, scipy, numba, highspy, h5py, matplotlib, pandas, xarray, dask, the test tools)"
	$(PY) -m pip install --quiet -e '.[dev,dask]'
	@echo "ubfmpc setup: compiling the numerical kernels once, so that no first run waits"
	$(PY) -m ubfmpc.kernels
	touch $(STAMP)

run: $(STAMP)  ## Experiment I with the defaults: archive + figures under results/
	$(VENV)/bin/ubfmpc run configs/exp1.yaml --out results

test: $(STAMP)  ## the whole test suite
	$(PY) -m pytest -q -n $(JOBS)

lint: $(STAMP)  ## ruff, and the architecture's import contracts (pyproject's [tool.importlinter])
	$(PY) -m ruff check src tests benchmarks examples tools
	$(VENV)/bin/lint-imports --no-cache
	$(PY) -m ruff format --check src tests benchmarks examples tools

type: $(STAMP)
	$(PY) -m mypy

check: lint type test  ## ruff, mypy, tests

bench: $(STAMP)  ## speed and memory against the targets → results/bench.json, docs/benchmarks.md
	$(PY) benchmarks/bench.py

paper: $(STAMP)  ## the paper sweep (Exp. I and II × UBF/WIN × StCF/InCF × 10 seeds), the misspecified-bound study for claim (f), and the report
	mkdir -p results/paper
	$(VENV)/bin/ubfmpc sweep configs/paper.yaml --jobs $(JOBS)
	$(VENV)/bin/ubfmpc sweep configs/studies/misspecified.yaml --out results/paper/sweep.h5 --jobs $(JOBS)
	$(VENV)/bin/ubfmpc report results/paper/sweep.h5 --out results/paper

docs-figures: $(STAMP)  ## every figure under docs/img/, from the current code: the studies of docs/studies.md swept afresh and reported (≈ 30 min on 2 cores)
	$(PY) tools/docs_figures.py --jobs $(JOBS)

clean:
	rm -rf $(VENV) build dist src/*.egg-info .pytest_cache .mypy_cache .ruff_cache .hypothesis
	find results -mindepth 1 ! -name .gitignore -delete 2>/dev/null || true
