# Two entry points: `make demo` and `make test`; both create .venv when needed.
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
OUT ?= out
# numba compiles the render's kernels into their cache once (about 7 s), here and not in a run
COMPILE_RENDER := from cpsnav.config import SensorConfig; from cpsnav.sensing import DepthCamera; c = DepthCamera(SensorConfig()); c.render((0, 0, 0), []); c.render_mm((0, 0, 0), [])

.PHONY: demo test bench bytecode lint clean docker-image docker-test

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev,dask,deploy,live,fast]'
	$(PY) -c "$(COMPILE_RENDER)"
	touch $(STAMP)

# the sources' bytecode, brought up to date (quick when it is): where PYTHONDONTWRITEBYTECODE
# is set, every process (a run's agents, a sweep's run processes, the tests' subprocesses)
# would otherwise compile them at its imports, about 0.07 s of each start
bytecode: $(STAMP)
	$(PY) -m compileall -q cpsnav channel agents

demo: bytecode
	$(VENV)/bin/cpsnav demo --out $(OUT)/demo

test: bytecode
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q

# every benchmark, then one table of all their targets (PASS/MISS); BENCH=--quick for a short one
bench: bytecode
	$(PY) benchmarks/bench_all.py $(BENCH)

# the image, offline on a debootstrap base if need be (docker/README.md); dockerd is started
# when none answers and stopped afterwards. `make test` runs the docker tests too.
docker-image: $(STAMP)
	$(PY) docker/build.py

docker-test: bytecode
	$(PY) -m pytest -q tests/test_docker.py tests/test_docker_compose.py

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) $(OUT)
