# The two commands a new user needs: `make demo` and `make test`. For the inner loop: `make lint`, `make test-fast`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast lint bootstrap system-packages clean

# Debian's own python3 needs python3-venv for `-m venv`; install it when the first try fails.
$(BIN)/python:
	$(PYTHON) -m venv $(VENV) || { rm -rf $(VENV); apt-get update -q && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -q python3-venv && $(PYTHON) -m venv $(VENV); }

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

bootstrap: $(STAMP)

# The training tests (a run stopped and resumed from its checkpoint) need torch, which nothing at run time imports,
# so only `make test` installs the training extra.
TRAIN_STAMP := $(VENV)/.train-installed
$(TRAIN_STAMP): pyproject.toml | $(STAMP)
	$(BIN)/pip install --quiet -e '.[test,train]'
	touch $(TRAIN_STAMP)

# Debian's chromium drives the browser tests; Playwright never downloads a browser.
# WeasyPrint (PDF reports) needs Pango and a font.
system-packages:
	@command -v chromium >/dev/null 2>&1 || { \
		echo "installing Debian's chromium for the browser tests"; \
		apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium fonts-dejavu-core; }
	@ldconfig -p | grep -q libpangoft2-1.0 || { \
		echo "installing Pango for the PDF reports"; \
		apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q libpango-1.0-0 libpangoft2-1.0-0 \
		libharfbuzz-subset0 fonts-dejavu-core; }

demo: bootstrap
	$(BIN)/iiw demo

test: bootstrap $(TRAIN_STAMP) system-packages
	$(BIN)/python -m pytest -q

# The inner loop: everything but the tests marked slow (crash loops, fuzzers, browsers, Dask, live sessions, the
# wheel), on SQLite only; `make test` runs those and the PostgreSQL variants too.
test-fast: bootstrap system-packages
	$(BIN)/python -m pytest -q -m "not slow and not postgres"

# mypy cannot read setup.py's package_dir: it sees the checked folders under their import names (iiw.server,
# iiw.pipelines) through these links, so that cross-module types are the real ones (config in pyproject.toml).
TYPECHECK_TREE := build/typecheck/iiw
$(TYPECHECK_TREE):
	mkdir -p $@
	ln -sfn ../../../server $@/server
	ln -sfn ../../../pipelines $@/pipelines

lint: bootstrap | $(TYPECHECK_TREE)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/python benchmarks/render_results.py --check

clean:
	rm -rf iiw-data .pytest_cache build

# Retrain the shipped neural models (pipelines/models/*.md) on the CPU; torch comes from the `train` extra and
# the data from ../shared/data. Checkpoints, logs and curves land in build/runs/ (not shipped); running it again
# resumes each run from its last checkpoint. On a CUDA machine: bash training/train_on_gpu.sh.
.PHONY: models
MODELS := pipelines/models
RUNS := build/runs
TRAIN := nice -n 19 $(BIN)/python -m training
models: bootstrap
	$(BIN)/pip install --quiet -e '.[train]'
	$(TRAIN).train_crackseg --steps 9000 --batch 16 --val-every 500 --flights 30 --flight-frames 4 \
		--checkpoint-dir $(RUNS)/crackseg --resume --out $(MODELS)/crackseg.onnx
	$(TRAIN).train_detector --se --epochs 4 --size 224 --checkpoint-dir $(RUNS)/skin_se_4 --resume \
		--out $(RUNS)/skin_se_4.onnx
	$(TRAIN).train_detector --se --epochs 4 --size 224 --init $(RUNS)/skin_se_4/last.pt \
		--checkpoint-dir $(RUNS)/skin_se_8 --resume --out $(MODELS)/skin_defects_se.onnx
	$(TRAIN).train_detector --no-se --epochs 4 --size 224 --checkpoint-dir $(RUNS)/skin_plain_4 --resume \
		--out $(MODELS)/skin_defects_plain.onnx
