# make run   set up .venv (when missing), build (or reuse) the default instance from the synthetic
#            Cuprite-like scene, run the paper's two experiments and its initial trials into
#            results/, and write results/REPORT.md
# make test  set up .venv (when missing) and run the test suite
# make test-fast  the suite without the tests marked slow (notebooks, long back-end runs, the bench, the wheel)
# make lint  ruff check and ruff format --check (rules in pyproject.toml)
# make docs  build the documentation site into docs/_build/html (notebooks at the reduced size; FULL=1 at full
#            size), warnings as errors; notebook executions are cached in the user cache folder, one cache per
#            version of the code, libraries and environment (docs/notebook_cache.py: unchanged sources execute
#            nothing, any change executes them again). make docs-serve serves it on http://127.0.0.1:8000
# make analysis  the approximation study (results/study/): analyze-efe at the paper's gamma with every pair, then the
#            paper's and the reference's back-ends with a gamma grid, at another prior scale and at another horizon,
#            and results/study/ANALYSIS.md across the four (default sizes: 43 minutes on 2 cores, measured with a
#            checkpoint folder per step; FULL=1 at the paper's size: many hours). The steps share one checkpoint
#            folder, so an interrupted run resumes and a step reuses what an earlier one computed under the same key
#            (the gamma grid's six regret runs at gamma 30 and the horizon's states: by their measured seconds about
#            3 of the 43 minutes, and about 80 minutes at FULL=1).
# make study-data  those analyses without their reference draws into docs/study_data/ (the docs' study pages;
#            CONDITIONS=paper,gamma copies only those, the others stay)
# make lock  refresh constraints.txt, the tested versions CI installs (make test CONSTRAINTS=constraints.txt)
#
# A Python >= 3.12 is needed (ArviZ 1.x and a current jax need it). The first one
# that runs is taken from: $(PYTHON) if given, python3.12, python3.13, python3.14,
# python3, then pyenv's installs under ~/.pyenv/versions.

# NumPyro's Trace_ELBO adds up its sites in the order of a set of their names, and Python seeds its string
# hashes anew in every process: the SVI back-end's programs then differ from process to process and are never
# found in the persistent compilation cache. One seed for every command run from here.
export PYTHONHASHSEED ?= 0

VENV    := .venv
BIN     := $(VENV)/bin
RESULTS := results
RUNS    ?= 100
TRIAL_RUNS ?= 20
# A pip constraints file for the install (CI passes constraints.txt; empty: the latest versions).
CONSTRAINTS ?=
LINT_PATHS := bandits evaluation inference models tests docs/conf.py docs/notebook_cache.py

FIND_PYTHON = for p in $(PYTHON) python3.12 python3.13 python3.14 python3 $$(ls -d $$HOME/.pyenv/versions/3.1[2-9]*/bin/python3 2>/dev/null | sort -V); do \
	  if command -v $$p >/dev/null 2>&1 && $$p -c 'import sys; sys.exit(sys.version_info < (3, 12))' >/dev/null 2>&1; then echo $$p; break; fi; \
	done

.PHONY: run test test-fast lint lock clean docs docs-serve analysis study-data

# --no-compile: pip does not byte-compile the ~10,500 installed modules (about 35 s of the 80 s install on 2 cores);
# Python compiles each one that is imported on its first import, once, into its __pycache__.
$(BIN)/.installed: pyproject.toml
	@py=$$($(FIND_PYTHON)); \
	if [ -z "$$py" ]; then echo "error: no Python >= 3.12 found (tried python3.12, python3.13, python3.14, python3, ~/.pyenv/versions); install one or pass PYTHON=/path/to/python3.12" >&2; exit 1; fi; \
	echo "setting up $(VENV) with $$py ($$($$py --version))"; \
	$$py -m venv $(VENV) && $(BIN)/pip install --quiet --no-compile --upgrade pip && \
	  $(BIN)/pip install --quiet --no-compile -e ".[test]" $(if $(CONSTRAINTS),-c $(CONSTRAINTS))
	@touch $@

run: $(BIN)/.installed
	$(BIN)/aif-cmab instance plot cuprite --out $(RESULTS)/instance
	$(BIN)/aif-cmab run --scenario stationary --runs $(RUNS) --out $(RESULTS)/stationary.nc
	$(BIN)/aif-cmab plot $(RESULTS)/stationary.nc --out $(RESULTS)/stationary.png
	$(BIN)/aif-cmab run --scenario dynamic --runs $(RUNS) --out $(RESULTS)/dynamic.nc
	$(BIN)/aif-cmab plot $(RESULTS)/dynamic.nc --out $(RESULTS)/dynamic.png
	$(BIN)/aif-cmab trials --runs $(TRIAL_RUNS) --out $(RESULTS)/trials.nc
	$(BIN)/aif-cmab report $(RESULTS)

STUDY   ?= $(RESULTS)/study
STUDY_SIZE := $(if $(FULL),--full,)
STUDY_PAIRS := --backends laplace,nuts --approximations laplace,mc,unscented
# FULL=1 tunes gamma on 20 runs per (pair, gamma), the paper's initial trials; each pair's best is then run at 100
STUDY_TUNING := $(if $(FULL),--tuning-runs 20,)
OTHER_HORIZON ?= $(if $(FULL),60,80)
# One checkpoint folder for the four: the gamma grid's analysis reuses the paper analysis' regret at gamma 30, the
# other horizon's reuses the gamma grid's states (evaluation/analysis_checkpoint.py).
STUDY_CHECKPOINT := --checkpoint $(STUDY)/checkpoint
analysis: $(BIN)/.installed
	$(BIN)/aif-cmab analyze-efe $(STUDY_SIZE) $(STUDY_CHECKPOINT) --out $(STUDY)/paper
	$(BIN)/aif-cmab analyze-efe $(STUDY_SIZE) $(STUDY_CHECKPOINT) $(STUDY_PAIRS) --gammas 10,30,100 $(STUDY_TUNING) --out $(STUDY)/gamma
	$(BIN)/aif-cmab analyze-efe $(STUDY_SIZE) $(STUDY_CHECKPOINT) $(STUDY_PAIRS) --regret-steps $(OTHER_HORIZON) --out $(STUDY)/horizon
	$(BIN)/aif-cmab analyze-efe $(STUDY_SIZE) $(STUDY_CHECKPOINT) $(STUDY_PAIRS) --scenario evaluation/approximation_study/dynamic_prior1.toml --out $(STUDY)/prior1
	$(BIN)/aif-cmab report --analysis $(STUDY)/paper $(STUDY)/gamma $(STUDY)/prior1 $(STUDY)/horizon --out $(STUDY)/ANALYSIS.md

# the analyses of make analysis, without the reference draws, into docs/study_data/ (what the docs build reads)
study-data: $(BIN)/.installed
	$(BIN)/python -m evaluation.approximation_study.docs_data $(STUDY) docs/study_data $(if $(CONDITIONS),--conditions $(CONDITIONS))

test: $(BIN)/.installed
	$(BIN)/python -m pytest -n 2 --dist loadscope --no-loadscope-reorder

test-fast: $(BIN)/.installed
	$(BIN)/python -m pytest -n 2 --dist loadscope --no-loadscope-reorder -m "not slow"

docs: $(BIN)/.installed
	cd docs && AIF_CMAB_QUICK=$(if $(FULL),0,1) MPLBACKEND=module://matplotlib_inline.backend_inline \
	  $(abspath $(BIN))/sphinx-build -W --keep-going -q -b html . _build/html
	@echo "built docs/_build/html/index.html"

docs-serve: docs
	$(BIN)/python -m http.server --directory docs/_build/html --bind 127.0.0.1 8000

lint: $(BIN)/.installed
	$(BIN)/ruff check $(LINT_PATHS)
	$(BIN)/ruff format --check $(LINT_PATHS)

lock: $(BIN)/.installed
	@{ echo "# Tested versions for CI (make lock writes this file; make test CONSTRAINTS=constraints.txt uses it)."; \
	   $(BIN)/pip freeze --exclude-editable | grep -v '^aif-cmab'; } > constraints.txt
	@echo "wrote constraints.txt ($$(grep -vc '^#' constraints.txt) pins)"

clean:
	rm -rf $(VENV) $(RESULTS) .pytest_cache docs/_build docs/reproduction .jupyter_cache
