# Two commands do everything, set-up included: `make demo` (the main job) and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
PLUGINS := $(sort $(wildcard plugins/*))
STAMP  := $(VENV)/.installed
CORE   := $(VENV)/.core-installed

.PHONY: demo test install benchmarks docs clean

# The main job needs the core, PyVista (its 3-D picture) and the plugins (about a minute); the tests
# also need the optional extras (PoreSpy, PyVista/VTK, Dask, LAMMPS, MPI: a few minutes).
$(CORE): pyproject.toml $(wildcard plugins/*/pyproject.toml)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[viz]' $(foreach p,$(PLUGINS),-e ./$(p))
	touch $(CORE)

$(STAMP): $(CORE)
	$(BIN)/python -m pip install --quiet -e '.[test,dask,analysis,viz,lammps]' -e './plugins/lbm[mpi]'
	$(BIN)/porosim warm
	touch $(STAMP)

install: $(STAMP)

demo: $(CORE)
	$(BIN)/porosim run

test: $(STAMP)
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) porosim-output
