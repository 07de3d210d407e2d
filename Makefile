# fiberdesign: every target builds or refreshes its own virtual environment.
#   make envelope   the main job: a bridging envelope (loading x rate, 60 cP) from the shipped model
#   make test       the test suite (unit + tiny engine runs, < 10 min)
#   make validate   long physics checks (pytest -m validation)
#   make docs       the documentation site into out/docs/html (executes the tutorial; under a minute)
#   make bench      benchmarks: engine throughput (hook overhead), flow solve and evaluation costs,
#                   the paper's scene size (one bridging run), check/envelope against one run, two-way against one-way,
#                   a full bridging run per atom-step against bare LAMMPS (per preset)
#   make fig14      the paper's Fig. 14 study (least bridging loading against rate; about 50 min on 2 cores)
#   make geometry   least loading against the restriction diameter (0.2-0.5 in, 7.5/15/30 g/L, 8 seeds) and the
#                   fiber length (6/10/20 mm at 0.25 in, 6 seeds); hours on 2 cores
#   make ladders    loading ladders (7.5/15/30 g/L, 1 kg/s, 12 seeds) at E = 180 and 270 MPa beside Fig. 14 (about 25 min)
#   make table3     the paper's Table 3 sweep (about 1 h on 2 cores; fig14 then reuses its shared runs)
#   make table3-two-way  cohesion and viscosity with two-way coupled runs (32 runs, about 40 min on 2 cores)
#   make table3-two-way-cohesion  cohesion, two-way, at 0.7 kg/s where half the runs bridge (60 runs, 30 seeds)
#   make settings   the presets against accurate's numerics on 20 scenes (>= 90 % agreement; about 15 min)
#   make time-vs-error  run time against error of the numerical knobs and the coupling interval, Pareto fronts (about 80 min)
#   make stability  extreme inputs x time-step multipliers: completed or named, none hangs (about 1 h)
#   make campaign   the shipped campaign (data/campaign/plan.toml, then replicates.toml: 32 of its points
#                   with 4 more seeds; the Table 3 box batch and the geometry's two batches; resumable; hours
#                   on 2 cores; the adaptive batches: README)
#   make model      train the shipped model on it (data/bridging_model.skops + card, dataset, plots)

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
# The stamp names a hash of pyproject.toml: editing the dependencies rebuilds the venv.
STAMP  := $(VENV)/.installed-$(shell cat pyproject.toml | sha1sum | cut -c1-12)

.PHONY: envelope test validate docs bench fig14 geometry ladders table3 table3-two-way table3-two-way-cohesion settings time-vs-error stability \
	calibrate campaign model clean

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "fiberdesign needs Python >= 3.11")'
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@rm -f $(VENV)/.installed-*
	@touch $@

envelope: $(STAMP)
	$(VENV)/bin/fiberdesign envelope --x loading --y rate --fix viscosity=60cP --out out/envelope --overwrite

calibrate: $(STAMP)
	$(VENV)/bin/fiberdesign calibrate --spheres 5 10 25 --out out/calibration --overwrite

test: $(STAMP)
	$(PY) -m pytest

validate: $(STAMP)
	$(PY) -m pytest -m validation

docs: $(STAMP)
	$(PY) -m sphinx -b html -W --keep-going docs out/docs/html
	@echo "open out/docs/html/index.html"

bench: $(STAMP)
	$(PY) benchmarks/throughput.py
	$(PY) benchmarks/flow.py
	$(PY) benchmarks/bridging.py
	$(PY) benchmarks/bridging.py --scene studies/fig14_base.toml --no-early-stop
	$(PY) benchmarks/answer_speed.py
	$(PY) benchmarks/coupling_cost.py
	$(PY) benchmarks/overhead.py --json benchmarks/results/overhead.json

fig14: $(STAMP)
	$(PY) studies/fig14.py --base studies/zone_e220_base.toml --out out/fig14 --runs out/runs --rates 1 2 \
		--loadings 5 7.5 10 15 20 30 --seeds 12

ladders: $(STAMP)
	for E in 180 270; do $(PY) studies/fig14.py --base studies/zone_e$${E}_base.toml --out out/ladder_e$$E --runs out/runs \
		--rates 1 --loadings 7.5 15 30 --seeds 12 || exit 1; done

table3: $(STAMP)
	$(PY) studies/table3.py --base studies/zone_base.toml --out out/table3 --runs out/runs --seeds 30 --cohesion 100

table3-two-way: $(STAMP)
	$(PY) studies/table3.py --base studies/two_way_base.toml --out out/table3_two_way --seeds 8 --cohesion 100 \
		--factors cohesion viscosity

table3-two-way-cohesion: $(STAMP)
	$(PY) studies/table3.py --base studies/two_way_mid_base.toml --out out/table3_two_way_cohesion --seeds 30 \
		--cohesion 100 --factors cohesion

settings: $(STAMP)
	$(PY) benchmarks/cheapest_setting.py --base studies/fig14_base.toml --out out/settings \
		--settings default balanced fast

time-vs-error: $(STAMP)
	$(PY) benchmarks/time_vs_error.py --out benchmarks/results/time_vs_error --runs out/time_vs_error/runs

stability: $(STAMP)
	$(PY) benchmarks/stability.py --out benchmarks/results/stability --runs out/stability/runs

campaign: $(STAMP)
	$(VENV)/bin/fiberdesign sample data/campaign/plan.toml --out data/campaign
	$(VENV)/bin/fiberdesign sample data/campaign/replicates.toml --out data/campaign
	$(VENV)/bin/fiberdesign sample studies/plans/table3_box.toml --out data/campaign_table3_box
	$(VENV)/bin/fiberdesign sample studies/plans/geometry.toml --out data/campaign_geometry --workers 2
	$(PY) studies/campaign_summary.py data/campaign_geometry --plan studies/plans/geometry.toml \
		--out studies/results/campaign_geometry --by fiber_length restriction_diameter
	$(VENV)/bin/fiberdesign sample studies/plans/geometry_second.toml --out data/campaign_geometry_second --workers 2
	$(PY) studies/campaign_summary.py data/campaign_geometry_second --plan studies/plans/geometry_second.toml \
		--out studies/results/campaign_geometry_second --by fiber_length restriction_diameter

geometry: $(STAMP)
	$(PY) studies/geometry.py --base data/campaign/base.toml --out out/geometry --runs out/runs --seeds 8
	$(PY) studies/geometry.py --base data/campaign/base.toml --out out/geometry_length --runs out/runs \
		--diameters 0.25 --lengths 6 10 20 --seeds 6

model: $(STAMP)
	$(VENV)/bin/fiberdesign train data/campaign data/campaign_* data/studies/* --out data/bridging_model --overwrite

clean:
	rm -rf $(VENV) out .pytest_cache
