# cpsnav in a container. `python docker/build.py` builds it (offline, on a debootstrap base
# when BASE cannot be pulled); by hand, from the repository root:
#   docker build -f docker/Dockerfile -t cpsnav .                      # online (pip in here)
#   docker build -f docker/Dockerfile -t cpsnav --build-arg BASE=IMAGE \
#     --build-arg WHEELHOUSE=.cache/docker/wheelhouse .                # offline
# BASE needs `python3` with `venv` (python:3.11-slim, or Debian bookworm's python3-venv).
# Keep its CPython minor the host's (PYTHON_MINOR): lockstep runs are then bit-identical.
ARG BASE=python:3.11-slim

# The dependencies, in a venv: rebuilt only when the wheelhouse changes, and the wheels stay
# out of the final image.
FROM ${BASE} AS deps
LABEL org.cpsnav.build=1
ARG WHEELHOUSE=docker/no-wheels
ARG PYTHON_MINOR=3.11
RUN python3 -c "import sys; v = '%d.%d' % sys.version_info[:2]; \
sys.exit(0 if v == '${PYTHON_MINOR}' else 'the base has Python ' + v + ', not ${PYTHON_MINOR}')"
RUN python3 -m venv /opt/venv
COPY ${WHEELHOUSE} /wheels
RUN if ls /wheels/*.whl >/dev/null 2>&1; then \
      /opt/venv/bin/pip install --no-cache-dir --no-index /wheels/*.whl \
      && touch /opt/venv/.offline; \
    fi

FROM ${BASE}
LABEL org.cpsnav.build=1
COPY --from=deps /opt/venv /opt/venv
WORKDIR /opt/cpsnav
COPY pyproject.toml README.md ./
COPY cpsnav ./cpsnav
COPY channel ./channel
COPY agents ./agents
COPY configs ./configs
# editable, as on the host: `cpsnav demo` and the paper commands find configs/ next to
# cpsnav/. Offline, the build backend (setuptools) is the wheelhouse's, already in the venv.
RUN if [ -e /opt/venv/.offline ]; then \
      /opt/venv/bin/pip install --no-cache-dir --no-index --no-deps --no-build-isolation -e . \
      && /opt/venv/bin/pip check; \
    else \
      /opt/venv/bin/pip install --no-cache-dir -e '.[deploy]'; \
    fi
# numba's cache of the render's kernels, compiled here once (about 7 s) and not in every
# container's sensor and guidance (a container's user may not write /app)
RUN /opt/venv/bin/python -c "from cpsnav.config import SensorConfig; \
    from cpsnav.sensing import DepthCamera; c = DepthCamera(SensorConfig()); \
    c.render((0, 0, 0), []); c.render_mm((0, 0, 0), [])"
# matplotlib wants a writable config folder; a container may run as any user (--user)
ENV PATH=/opt/venv/bin:$PATH MPLCONFIGDIR=/tmp/matplotlib PYTHONDONTWRITEBYTECODE=1
ENTRYPOINT ["cpsnav"]
CMD ["--help"]
