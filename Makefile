# The analysis as a DAG of make targets (cookiecutter-data-science style).
# `make all` installs, simulates a study into data/raw only if RAW is not given and data/raw is empty, runs every stage.
# `make test` runs the test suite. Each stage also skips itself when its inputs are unchanged.

PYTHON   ?= python3
VENV     ?= .venv
PY       := $(VENV)/bin/python
RAW      ?= data/raw
OUT      ?= data/processed
REPORTS  ?= reports
JOBS     ?=
PARTICIPANTS ?= 6
SEED     ?= 1
EXPECTED ?= tests/expected/summary_default_study.json
STAGE_ARGS = --raw $(RAW) --out $(OUT) --reports $(REPORTS) $(if $(STRICT),--strict)
JOBS_ARG = $(if $(JOBS),--jobs $(JOBS))

.PHONY: all install raw extract metrics transmissibility ratings statistics predicted check model-report p20 report discrepancy test test-fast test-slow test-reference bench clean help

# The stage targets follow the stage registry (pipeline/stages/registry.py: each stage's inputs and
# outputs), checked by tests/stages/test_registry.py: a target depends on the stages whose tables it reads.
all: install raw extract metrics transmissibility ratings statistics predicted model-report discrepancy report
	@echo "done: tables in $(OUT)/, reports in $(REPORTS)/"

help:
	@echo "make all | make test | make test-reference | make bench | make check EXPECTED=file | make <stage> (extract metrics transmissibility ratings statistics predicted model-report discrepancy report)"

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $@

install: $(VENV)/.installed

# Raw data is immutable. Whether a SIMULATED study may be written is decided by the package (raw-status):
# only into the default data/raw (RAW not given), only when it is missing or holds no file; a folder
# named with RAW= is never written to. raw-status exits 2, naming the problem, for a folder it cannot use.
RAW_DEFAULT := $(if $(filter file,$(origin RAW)),--default)
raw: install
	@action=$$($(PY) -m pipeline raw-status --raw $(RAW) $(RAW_DEFAULT)) || exit $$?; \
	if [ "$$action" = simulate ]; then \
		echo "$(RAW) is empty: writing a SIMULATED study there ($(PARTICIPANTS) participants)"; \
		$(PY) -m pipeline simulate-study --raw $(RAW) --participants $(PARTICIPANTS) --seed $(SEED) $(if $(JOBS),--jobs $(JOBS)); \
	fi

extract: raw
	$(PY) -m pipeline extract $(STAGE_ARGS) $(JOBS_ARG)

metrics: extract
	$(PY) -m pipeline metrics $(STAGE_ARGS) $(JOBS_ARG) $(if $(WEIGHTINGS),--weightings $(WEIGHTINGS))

transmissibility: extract
	$(PY) -m pipeline transmissibility $(STAGE_ARGS) $(JOBS_ARG)

ratings: metrics
	$(PY) -m pipeline ratings $(STAGE_ARGS)

statistics: ratings
	$(PY) -m pipeline statistics $(STAGE_ARGS) $(JOBS_ARG)

predicted: statistics
	$(PY) -m pipeline predicted $(STAGE_ARGS)

# Compare this run's summary statistics with the committed expected ones (EXPECTED=file).
check: statistics
	$(PY) -m pipeline check --out $(OUT) --expected $(EXPECTED)

model-report: install
	$(PY) -m pipeline model-report $(STAGE_ARGS)

# The SIMULATED P20 beside the thesis's Table 5.1: when the study is simulated and has no P20 of
# its own, P20 is simulated alone into data/interim (never into data/raw; P20= names another folder) and read by the ETL.
P20      ?= data/interim/p20
p20: raw
	@if [ -f $(RAW)/SIMULATED.txt ] && [ ! -f $(RAW)/ratings/P20.csv ]; then \
		action=$$($(PY) -m pipeline raw-status --raw $(P20)/raw --default) || exit $$?; \
		if [ "$$action" = simulate ]; then \
			$(PY) -m pipeline simulate-study --raw $(P20)/raw --participants 20 --select P20 --exposures-only --seed $(SEED) \
				$(if $(JOBS),--jobs $(JOBS)) || exit 1; \
		fi; \
		$(PY) -m pipeline extract --raw $(P20)/raw --out $(P20)/processed $(JOBS_ARG) || exit 1; \
		$(PY) -m pipeline metrics --raw $(P20)/raw --out $(P20)/processed $(JOBS_ARG) || exit 1; \
		$(PY) -m pipeline ratings --raw $(P20)/raw --out $(P20)/processed || exit 1; \
	fi

report: extract transmissibility ratings statistics predicted model-report discrepancy p20
	$(PY) -m pipeline report $(STAGE_ARGS) \
		$$([ -f $(P20)/processed/ratings.parquet ] && echo --p20-ratings $(P20)/processed/ratings.parquet)

# Where the 10-DOF model and the measured characterisation disagree, and which missing effects explain it
# (reports/discrepancy/effects.json; skipped when the table, settings and code have not changed).
discrepancy: transmissibility
	$(PY) -m pipeline discrepancy $(STAGE_ARGS)

# The fast tests in parallel (one worker per core, a file per worker), then the slow ones (the hidden-effect
# suite, the mixed-model recovery) in one process that prints their tables and runs its own workers.
# (`make test-fast` and `make test-slow` run one phase each.)
test: test-fast test-slow

test-fast: install
	$(PY) -m pytest -q -m "not slow" -n auto --dist loadfile

test-slow: install
	$(PY) -m pytest -q -m "slow and not reference" -s

# The workflow on 40 draws from the independent reference car (about 10 minutes; not in `make test`)
test-reference: install
	$(PY) -m pytest -q -m reference -s tests/discrepancy/test_reference_suite_slow.py

bench: install
	$(PY) bench/bench_stages.py
	$(PY) bench/bench_stages.py --participants 24
	$(PY) bench/bench_etl.py
	$(PY) bench/bench_dynamics.py
	$(PY) bench/bench_simulate.py
	$(PY) bench/bench_discrepancy.py

clean:
	rm -rf $(OUT)/* $(REPORTS)/* data/interim
