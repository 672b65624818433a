# The README's two commands: `make paper` (set up, build the FMUs, run the main job) and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= out

.PHONY: paper test fmus demo clean

paper: $(STAMP)
	$(BIN)/eppo build
	$(BIN)/eppo paper --out $(OUT)/paper

# Build first, so that the session's own flights run the compiled kernels users fly after `eppo build`
# (the kernels are imported when the tests are collected, before any fixture could build them).
test: $(STAMP)
	$(BIN)/eppo build
	$(BIN)/python -m pytest

fmus: $(STAMP)
	$(BIN)/eppo build

demo: fmus
	$(BIN)/eppo demo --out $(OUT)/demo

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,interop,kernels]'
	$(BIN)/python -c "from orchestrator.interop import make_ecos_executable as m; m()"
	touch $(STAMP)

clean:
	rm -rf $(VENV) build $(OUT) *.egg-info
