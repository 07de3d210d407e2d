# fiberdesign: every target builds or refreshes its own virtual environment.
#   make envelope   the main job (until the surrogate lands: the bending calibration)
#   make test       the test suite (unit + tiny engine runs, < 10 min)
#   make validate   long physics checks (pytest -m validation)
#   make bench      benchmarks: engine throughput (hook overhead), flow solve and evaluation costs

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
# The stamp names a hash of pyproject.toml: editing the dependencies rebuilds the venv.
STAMP  := $(VENV)/.installed-$(shell cat pyproject.toml | sha1sum | cut -c1-12)

.PHONY: envelope test validate bench calibrate clean

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "fiberdesign needs Python >= 3.11")'
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@rm -f $(VENV)/.installed-*
	@touch $@

envelope: $(STAMP)
	@echo "fiberdesign: the bridging surrogate has not landed yet; running the bending calibration instead."
	$(VENV)/bin/fiberdesign calibrate --spheres 5 10 25 --out out/calibration

calibrate: envelope

test: $(STAMP)
	$(PY) -m pytest

validate: $(STAMP)
	$(PY) -m pytest -m validation

bench: $(STAMP)
	$(PY) benchmarks/throughput.py
	$(PY) benchmarks/flow.py

clean:
	rm -rf $(VENV) out .pytest_cache
