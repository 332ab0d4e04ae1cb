# sacrum-nav: install, test, demo. Everything a fresh machine needs is installed from here.
PYTHON ?= python3.11
VENV ?= .venv
BIN := $(VENV)/bin
# The CPU build of torch; a torch that is already importable (e.g. with CUDA) is kept as it is.
TORCH_SPEC ?= torch==2.13.0
TORCH_PIP_ARGS ?=

.PHONY: install test lint typecheck pytest demo bench clean

install: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -c "import torch" 2>/dev/null || $(BIN)/python -m pip install --quiet $(TORCH_PIP_ARGS) "$(TORCH_SPEC)"
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $@

lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

typecheck: install
	$(BIN)/mypy

pytest: install
	$(BIN)/pytest -q

test: lint typecheck pytest

# The newcomer's path, as far as it is built: a small synthetic cohort (reused when it is there).
DEMO ?= demo
demo: install
	@if [ -d $(DEMO)/raw/S03 ]; then echo "reusing the synthetic cohort in $(DEMO)/raw"; \
	else $(BIN)/sacrum-data synth $(DEMO)/raw --subjects 3 --seed 1 --preset tiny --force; fi
	$(BIN)/sacrum-data ingest $(DEMO)/raw --out $(DEMO)/grids
	$(BIN)/sacrum-data label $(DEMO)/grids --from-truth $(DEMO)/raw/_truth
	$(BIN)/sacrum-data split $(DEMO)/grids --val 1 --test 1 --seed 0
	$(BIN)/sacrum-data sheet $(DEMO)/grids --subject S01 --out $(DEMO)/S01_sheet.png
	$(BIN)/sacrum-data info $(DEMO)/grids
	@echo "raw recordings: $(DEMO)/raw (hidden truth in $(DEMO)/raw/_truth); grid dataset: $(DEMO)/grids;"
	@echo "contact sheet of S01 with its sacrum bins outlined: $(DEMO)/S01_sheet.png"

bench: install
	$(BIN)/python bench/synth_cohort.py --subjects 34 --preset paper --out bench/out/cohort

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache build *.egg-info
