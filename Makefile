# pdmap: two commands do everything.
#   make reproduce   set up .venv, run every notebook, write results/
#   make test        set up .venv, run the test suite (notebooks included, small sizes)
#   make lab         open JupyterLab on notebooks/
#   make bench       speed against peers: the SOM, prediction, the simulated rig, vision, 3-D maps (benchmarks/RESULTS.md)
#   make docs        the course as a static site in build/docs/html (run make reproduce first for outputs)
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
TIMEOUT ?= 3600

export MPLBACKEND := Agg

.PHONY: reproduce test lab bench docs clean-venv

# Re-install only when the pins or the package metadata change.
$(STAMP): environment.txt pyproject.toml
	@$(PY) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "error: pdmap needs Python >= 3.11 (set PY=python3.11)")'
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -r environment.txt -e .
	touch $@

reproduce: $(STAMP)
	@$(BIN)/python -m pdmap._repo.notebooks --timeout $(TIMEOUT)
	@echo "figures in results/figures/, tables in results/tables/, executed notebooks in results/notebooks/"

# On every core (pytest-xdist): each notebook run is a test of its own, every other module
# runs whole on one worker, the longest first (tests/conftest.py). JOBS=0: in pytest's own
# process, one test at a time.
JOBS ?= auto
test: $(STAMP)
	$(BIN)/python -m pytest -n $(JOBS)

bench: $(STAMP)
	$(BIN)/python -m pip install -q -r benchmarks/requirements.txt
	$(BIN)/python benchmarks/run_all.py

# The course site (docs/conf.py): the notebooks, the lecturer's pack, README, the API.
# Notebooks are not executed here: each shows the outputs of its copy in results/notebooks/,
# so run `make reproduce` first; one without a copy, or whose copy ran other code, is shown
# without outputs and its page says so. -E reads every page at every build, so that -W
# (warnings are errors: a broken docstring fails) sees every warning, not only new ones.
docs: $(STAMP)
	$(BIN)/python -m sphinx -b html -W --keep-going -E -q -d build/docs/doctrees docs build/docs/html
	@echo "the site: build/docs/html/index.html"

lab: $(STAMP)
	# figures inline, not Agg; the arithmetic of make reproduce (pdmap/_repo/arithmetic.py)
	env -u MPLBACKEND $$($(BIN)/python -m pdmap._repo.arithmetic) $(BIN)/jupyter lab --notebook-dir=notebooks

clean-venv:
	rm -rf $(VENV)
