# Two entry points: `make demo` and `make test`; both create .venv when needed.
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
OUT ?= out

.PHONY: demo test bench lint clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev,dask,deploy,live]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/cpsnav demo --out $(OUT)/demo

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) benchmarks/core_speed.py
	$(PY) benchmarks/channel_speed.py
	$(PY) benchmarks/shim_overhead.py
	$(PY) benchmarks/graph_speed.py
	$(PY) benchmarks/sweep_speed.py
	$(PY) benchmarks/live_overhead.py

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) $(OUT)
