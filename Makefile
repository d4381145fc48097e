# predrl: every target creates .venv and installs the package on first use.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp

# Sweeps: `make sweep-sampling` (full size), `make sweep-sampling QUICK=1` (the quick size,
# 3 runs x 5 s per experiment, written to results/<study>-quick), extra Hydra overrides in ARGS,
# e.g. `make sweep-horizon ARGS="runner.n_jobs=-1"`. Rerunning a target resumes the study.
# The study lists and the quick size are read from predrl/studies/__init__.py (standard library
# only, so the system's python3 reads it before .venv exists).
QUICK   ?=
ARGS    ?=
RESULTS ?= results
STUDIES := $(shell $(PYTHON) -m predrl.studies paper)
PAPER_STUDIES := $(shell $(PYTHON) -m predrl.studies all)
QUICK_OVERRIDES := $(shell $(PYTHON) -m predrl.studies quick)
comma := ,
empty :=
space := $(empty) $(empty)
ONLY  := $(subst $(space),$(comma),$(STUDIES))
quick      = $(filter 1 yes true,$(QUICK))
study_name = $(if $(quick),$(1)-quick,$(1))

.PHONY: docs test chromium check-bounds bench bench-quick lint clean install sweeps figures paper-figures paper paper-systems paper-ablation paper-sensitivity $(addprefix sweep-,$(STUDIES))

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# the HTML report's browser test (tests/test_html_report.py) needs Debian's headless chromium;
# pytest-xdist runs the suite on every core (-n auto), a module's tests in one worker, the
# modules in the order tests/conftest.py sorts them (engine-free first: the engines' warm-up
# runs meanwhile); `PYTEST_XDIST=` runs it in one process
PYTEST_XDIST ?= -n auto --dist loadfile --no-loadscope-reorder
test: $(STAMP) chromium
	$(PY) -m pytest -q $(PYTEST_XDIST)

chromium:
	@command -v chromium >/dev/null 2>&1 || { apt-get update -qq && \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; }

# check-bounds: short closed loops of every agent x solver on each built-in system, compiled
# with numba's bounds checking in a fresh numba cache (python -m predrl.tools.check; about 2 min of
# CPU per system, so not part of `make test`, which runs the same loops in plain Python);
# .ci/run runs it as `make -j2 -O check-bounds`
BOUNDS_SYSTEMS := endi kinematic pendulum
check-bounds: $(addprefix check-bounds-,$(BOUNDS_SYSTEMS))

check-bounds-%: $(STAMP)
	$(PY) -m predrl.tools.check system=$* --steps 3

# bench: the per-step table with the CasADi anchor (needs `.[bench]` or `.[dev]`; the column
# says "not installed" otherwise), then the whole-paper projection from run 0 of every cell;
# bench-quick: the projection alone from the first 3 s of every cell (~15 s)
bench: $(STAMP)
	$(PY) -m predrl.tools.bench
	$(PY) -m predrl.tools.projection --window full

bench-quick: $(STAMP)
	$(PY) -m predrl.tools.projection --window 3

# docs: the configuration reference regenerated from the schema, then the mkdocs site into
# site/ (--strict: a broken link or a missing page fails); `.[docs]` is in `.[dev]` too
docs: $(STAMP)
	$(PY) docs/hooks/config_reference.py
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --quiet

lint: $(STAMP)
	$(VENV)/bin/ruff check predrl analysis tests

# one study = sweeps/<study>.yaml run by the Hydra app, then its analysis (tables, figures);
# another system (`ARGS="system=kinematic"`) writes to $(RESULTS)/<system>/<study>
SYSTEM   = $(patsubst system=%,%,$(filter system=%,$(ARGS)))
sys_root = $(if $(filter-out endi,$(SYSTEM)),$(RESULTS)/$(SYSTEM),$(RESULTS))

$(addprefix sweep-,$(STUDIES)): sweep-%: $(STAMP)
	$(PY) -m predrl --config-dir sweeps --config-name $* results_dir=$(sys_root) \
	    study=$(call study_name,$*) $(if $(quick),$(QUICK_OVERRIDES)) $(ARGS)
	$(PY) -m analysis $(sys_root)/$(call study_name,$*)

sweeps: $(addprefix sweep-,$(STUDIES))

# the paper's three studies at full size into results/paper/<study>/, then one report per
# study and results/paper/REPORT.md; first the same studies on the other systems, at the size
# of their modules' STUDY_SIZE, into results/paper/<system>/ (paper-systems; README, "Other
# systems"); paper-sensitivity adds the solver-sensitivity study
OTHER_SYSTEMS := kinematic pendulum

paper: paper-systems
	$(PY) -m predrl.studies.paper --root results/paper $(if $(quick),--quick) $(ARGS)

paper-systems: $(STAMP)
	for s in $(OTHER_SYSTEMS); do \
	    $(PY) -m predrl.studies.paper --root results/paper --system $$s $(if $(quick),--quick) $(ARGS) \
	    || exit $$?; done

# the ablation: each reproduction switch from profile=paper to rcognita's value and back from
# profile=rcognita, plus the frozen-critic control, into results/paper/ablation/ and
# results/paper/ablation-rcognita/ (ABLATION.md); about 35 min + 4.7 h on 2 cores
paper-ablation: $(STAMP)
	$(PY) -m predrl.studies.ablation --side paper --root results/paper $(if $(quick),--quick) $(ARGS)
	$(PY) -m predrl.studies.ablation --side rcognita --root results/paper $(if $(quick),--quick) $(ARGS)

paper-sensitivity: $(STAMP)
	$(PY) -m predrl.studies.paper --root results/paper $(if $(quick),--quick) $(ARGS) --studies sensitivity

# the analysis of every study under $(RESULTS): from its raw runs/ or, when absent, from its
# committed runs.parquet (no run is computed), then results/paper/REPORT.md; figure flags in
# ARGS, e.g. `make paper-figures ARGS="--stat median --format svg"`

figures: $(STAMP)
	$(PY) -m analysis --all $(RESULTS) $(ARGS)
	@if [ -d "$(RESULTS)/paper" ]; then \
	    echo "$(PY) -m analysis --combine $(RESULTS)/paper --only $(ONLY)"; \
	    $(PY) -m analysis --combine $(RESULTS)/paper --only $(ONLY) $(ARGS); \
	fi

paper-figures: $(STAMP)
	$(PY) -m analysis --html $(addprefix results/paper/,$(PAPER_STUDIES)) \
	    $(foreach s,$(OTHER_SYSTEMS),$(addprefix results/paper/$(s)/,$(STUDIES))) $(ARGS)
	for s in $(OTHER_SYSTEMS); do \
	    $(PY) -m analysis --combine results/paper/$$s --only $(ONLY) --html $(ARGS) \
	    || exit $$?; done
	$(PY) -m analysis --combine results/paper --only $(ONLY) --html $(ARGS)

clean:
	rm -rf $(VENV) build site *.egg-info .pytest_cache .ruff_cache outputs multirun results/bench
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
