# Two commands do everything, set-up included: `make demo` (the main job) and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
PLUGINS := $(sort $(wildcard plugins/*))
STAMP  := $(VENV)/.installed

.PHONY: demo test install benchmarks docs clean

$(STAMP): pyproject.toml $(wildcard plugins/*/pyproject.toml)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,dask,analysis,viz,lammps]' $(foreach p,$(filter-out plugins/lbm,$(PLUGINS)),-e ./$(p)) -e './plugins/lbm[mpi]'
	$(BIN)/porosim warm
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/porosim run

test: $(STAMP)
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) porosim-output
