# The inscore dashboard for a class: one worker process per core, non-root, pinned dependencies
# (constraints/py3.11.txt: install.sh takes the pins of the image's Python).
#   docker build -t inscore .
#   docker run --rm -p 5006:5006 -e INSCORE_ALLOW_WEBSOCKET_ORIGIN=localhost:5006 inscore
# Settings come from the environment (see the README, "Running it for a class").
# CI runs the same install command and the same serve command (tests/test_deploy_image.py
# checks that these lines match .ci/run and the README), and scripts/docker-smoke.sh builds
# and runs this image when a Docker daemon is there.
FROM python:3.11-slim

ENV PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PIP_NO_CACHE_DIR=1 \
    NUMBA_CACHE_DIR=/home/inscore/.cache/numba \
    INSCORE_ADDRESS=0.0.0.0 \
    INSCORE_PORT=5006 \
    INSCORE_SLIM=1

RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin inscore

WORKDIR /app
COPY pyproject.toml README.md ./
COPY constraints/ constraints/
COPY scripts/ scripts/
COPY inscore/ inscore/
COPY app/ app/

# The same install as CI and the README (pip -c constraints/py3.11.txt into /app/.venv: the
# runtime only, no test or documentation tools, and with INSCORE_SLIM=1 without the test
# suites the libraries ship); it also compiles the numba kernels once. Run
# it as the server's user so the numba cache is theirs; the code itself stays root-owned
# (read-only for the server).
RUN install -d -o inscore -g inscore /app/.venv /home/inscore/.cache /home/inscore/.cache/numba \
    && chown inscore:inscore /app
USER inscore
RUN bash scripts/install.sh
USER root
RUN chown root:root /app
USER inscore

EXPOSE 5006
HEALTHCHECK --interval=30s --timeout=10s --start-period=60s --retries=3 \
    CMD ["/app/.venv/bin/inscore", "dashboard", "--healthcheck"]
CMD ["/app/.venv/bin/inscore", "dashboard"]
