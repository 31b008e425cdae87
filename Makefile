# `make test` and `make demo` work on a fresh machine: they create .venv and install what is missing.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed

.PHONY: test demo install clean slow notebooks

$(STAMP): pyproject.toml requirements-lock.txt
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	# torch first, pinned: an unpinned torch resolves to a multi-GB CUDA build
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -r requirements-lock.txt
	$(BIN)/python -m pip install -q --no-deps -e .
	# bytecode now: where PYTHONDONTWRITEBYTECODE is set every command would recompile the package (0.1-0.2 s of a cold start)
	$(BIN)/python -m compileall -q reground_ppl
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest -q -p no:cacheprovider

slow: $(STAMP)
	$(BIN)/python -m pytest -q -p no:cacheprovider -m slow

# re-execute the notebooks and write them back with their outputs (after new weights or recorded studies)
notebooks: $(STAMP)
	$(BIN)/python notebooks/execute.py

demo: $(STAMP)
	$(BIN)/reground demo

clean:
	rm -rf $(VENV) build *.egg-info
