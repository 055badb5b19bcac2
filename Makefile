# Set-up is part of every target: a fresh machine needs only Python >= 3.10 and pip.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
# The CPU build of torch; override for a GPU build, e.g. make TORCH_SPEC='torch==2.13.0' ...
TORCH_SPEC ?= torch==2.13.0
STAMP := $(VENV)/.installed
ARGS ?=
# pytest-xdist workers for `make test` and `make test-slow`: one per core (TEST_WORKERS=0: one
# process).
TEST_WORKERS ?= auto

.PHONY: setup train test test-slow lint bench reproduce-small study2 study2-pilot mutation clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "$(TORCH_SPEC)"
	$(PY) -m pip install --quiet -e ".[dev,sweep,tensorboard]"
	touch $(STAMP)

## Train the default job: plain PPO on the 2-room task (ARGS="key=value ..." to override).
train: $(STAMP)
	$(PY) -m infodist.train $(ARGS)

## The test suite (slow checks excluded; see test-slow), its tests spread over the cores.
test: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS) $(ARGS)

test-slow: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS) -m slow $(ARGS)

lint: $(STAMP)
	$(VENV)/bin/ruff check infodist tests scripts
	$(VENV)/bin/ruff format --check infodist tests scripts

## Throughput benchmark: raw env rate vs our training loop vs torch-ac (docs/benchmarks.md);
## ~30 min on 2 cores (every row 3 times, the sweep rows included). ARGS="--no-scaling --no-sweep
## --repeats 1" for a quick look.
bench: $(STAMP)
	$(PY) -m pip install --quiet -e ".[bench]"
	$(PY) -m scripts.bench $(ARGS)

## The study at reduced budgets (hours on 2 cores; resumable): results/paper-small/.
reproduce-small: $(STAMP)
	PY=$(PY) bash scripts/reproduce_small.sh

## study2 (results/study2/PLAN.md): every run of the plan from a worktree of its pinned
## STUDY2_REV (.study2/code), on its BACKEND, each finished step exported to
## results/study2/runs (commit it: a fresh machine skips what is there), then the report;
## resumable (rerun to continue), STUDY2_HOURS=2.5 stops between steps before the sitting's end.
## Refuses to start while PLAN.md's STUDY2_REV or BACKEND, or the lava budgets, are TBD.
study2: $(STAMP)
	$(PY) -m scripts.study2

## study2's pilot (PLAN.md, "Budgets"; not study data): explore on lava and n3_lava for
## 1.2M frames, 3 seeds, then the budget rule; BACKEND=gym|batched, resumable.
study2-pilot: $(STAMP)
	PY=$(PY) BACKEND=$(BACKEND) bash scripts/study2_pilot.sh

## Mutation testing (mutmut) of the formula and study-logic modules in pyproject's
## [tool.mutmut]; ~1 h on 2 cores, resumable; not part of CI. Score: docs/testing.md.
mutation: $(STAMP)
	$(PY) -m pip install --quiet "mutmut>=3.10"
	$(VENV)/bin/mutmut run --max-children 2 || true
	$(VENV)/bin/mutmut results --all true > mutmut-results.txt || $(VENV)/bin/mutmut results > mutmut-results.txt
	$(PY) scripts/mutation_score.py mutmut-results.txt --triage

clean:
	rm -rf runs multirun outputs .pytest_cache
