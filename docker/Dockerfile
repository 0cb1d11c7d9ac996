# cpsnav in a container. `python docker/build.py` builds it (offline, on a debootstrap base
# when BASE cannot be pulled); by hand, from the repository root:
#   docker build -f docker/Dockerfile -t cpsnav .                      # online (pip in here)
#   docker build -f docker/Dockerfile -t cpsnav --build-arg BASE=IMAGE \
#     --build-arg WHEELHOUSE=.cache/docker/wheelhouse .                # offline
# BASE needs `python3` with `venv` (python:3.11-slim, or Debian bookworm's python3-venv).
# Keep its CPython minor the host's (PYTHON_MINOR): lockstep runs are then bit-identical.
ARG BASE=python:3.11-slim

FROM ${BASE} AS build
ARG WHEELHOUSE=docker/no-wheels
ARG PYTHON_MINOR=3.11
RUN python3 -c "import sys; v = '%d.%d' % sys.version_info[:2]; \
sys.exit(0 if v == '${PYTHON_MINOR}' else 'the base has Python ' + v + ', not ${PYTHON_MINOR}')"
RUN python3 -m venv /opt/venv
# the dependencies first: this layer is reused while the wheelhouse is unchanged
COPY ${WHEELHOUSE} /wheels
RUN if ls /wheels/*.whl >/dev/null 2>&1; then \
      /opt/venv/bin/pip install --no-cache-dir --no-index /wheels/*.whl; \
    fi
WORKDIR /opt/cpsnav
COPY pyproject.toml README.md ./
COPY cpsnav ./cpsnav
COPY channel ./channel
COPY agents ./agents
COPY configs ./configs
# editable, as on the host: `cpsnav demo` and the paper commands find configs/ next to cpsnav/
RUN if ls /wheels/*.whl >/dev/null 2>&1; then \
      /opt/venv/bin/pip install --no-cache-dir --no-index --find-links /wheels --no-deps -e . \
      && /opt/venv/bin/pip check; \
    else \
      /opt/venv/bin/pip install --no-cache-dir -e .; \
    fi

FROM ${BASE}
COPY --from=build /opt/venv /opt/venv
COPY --from=build /opt/cpsnav /opt/cpsnav
WORKDIR /opt/cpsnav
# matplotlib wants a writable config folder; a container may run as any user (--user)
ENV PATH=/opt/venv/bin:$PATH MPLCONFIGDIR=/tmp/matplotlib PYTHONDONTWRITEBYTECODE=1
ENTRYPOINT ["cpsnav"]
CMD ["--help"]
