# Two entry points: `make demo` and `make test`; both create .venv when needed.
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
OUT ?= out
# numba compiles the render's kernels into their cache once (about 7 s), here and not in a run
COMPILE_RENDER := from cpsnav.config import SensorConfig; from cpsnav.sensing import DepthCamera; c = DepthCamera(SensorConfig()); c.render((0, 0, 0), []); c.render_mm((0, 0, 0), [])

.PHONY: demo test bench lint clean docker-image docker-test

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev,dask,deploy,live,fast]'
	$(PY) -c "$(COMPILE_RENDER)"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/cpsnav demo --out $(OUT)/demo

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q

# every benchmark, then one table of all their targets (PASS/MISS); BENCH=--quick for a short one
bench: $(STAMP)
	$(PY) benchmarks/bench_all.py $(BENCH)

# the image, offline on a debootstrap base if need be (docker/README.md); dockerd is started
# when none answers and stopped afterwards. `make test` runs the docker tests too.
docker-image: $(STAMP)
	$(PY) docker/build.py

docker-test: $(STAMP)
	$(PY) -m pytest -q tests/test_docker.py tests/test_docker_compose.py

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) $(OUT)
