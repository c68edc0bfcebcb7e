# citrus-planner: the planning service in one container.
#   docker build -t citrus-planner .
#   docker run --rm -p 127.0.0.1:8000:8000 --cpus 2 citrus-planner
# One uvicorn process; its lifespan starts the pool of planning workers (CITRUS_WORKERS: size
# it to the CPUs the container gets). Every setting is a CITRUS_* environment variable
# (docs/service.md); the command passes none, so `docker run -e CITRUS_PORT=9000` is obeyed.
# deploy/test-image.sh builds and runs this file on a base made from Debian packages
# (docs/deployment.md).
FROM python:3.11-slim

# The venv at /opt/venv: the same file works on the official image (python in /usr/local) and
# on Debian's python3.11 (whose system site-packages pip refuses to touch, PEP 668).
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    VIRTUAL_ENV=/opt/venv \
    PATH=/opt/venv/bin:$PATH \
    NUMBA_CACHE_DIR=/var/cache/citrus-planner/numba

# libgomp1: pin's and coal's wheels link the system OpenMP runtime (slim images lack it:
# "ImportError: libgomp.so.1" at the first import of pinocchio).
RUN apt-get update \
    && apt-get install -y --no-install-recommends libgomp1 \
    && apt-get clean \
    && rm -rf /var/lib/apt/lists/* /var/cache/apt/*.bin

# A numeric UID/GID, used numerically below: Kubernetes' runAsNonRoot can only verify a number.
RUN groupadd --gid 10001 planner \
    && useradd --uid 10001 --gid 10001 --create-home --shell /usr/sbin/nologin planner \
    && python3 -m venv /opt/venv

# The dependencies in their own layer, exactly the tested versions (requirements.lock, written
# by deploy/lock.py): rebuilt only when the lock changes, not on an edit of the README or code.
COPY requirements.lock /tmp/requirements.lock
RUN pip install --no-deps -r /tmp/requirements.lock \
    && pip check \
    && rm /tmp/requirements.lock

WORKDIR /app
COPY pyproject.toml README.md ./
COPY clients ./clients
COPY app ./app
COPY examples ./examples
# --no-deps: the lock above is the whole closure; the client first, the service depends on it.
RUN pip install --no-deps ./clients/python . \
    && pip check \
    && mkdir -p "$NUMBA_CACHE_DIR" \
    && chown -R 10001:10001 /var/cache/citrus-planner

USER 10001:10001
# Compile the numba kernels into the image's cache (and prove the robot loads). The cache stays
# writable by the service's UID: numba keys its entries to the CPU, so on a CPU unlike the
# build machine's it compiles again at the first start (169 s with two workers on a 2-core
# machine) and stores the result beside; /readyz and the health check's start period allow for
# it.
RUN citrus-planner plan examples/paper_table6.json --compact > /dev/null \
    && citrus-planner plan examples/small_tree.json --compact > /dev/null

# The defaults for a container; -e CITRUS_... overrides any of them.
ENV CITRUS_HOST=0.0.0.0 \
    CITRUS_PORT=8000 \
    CITRUS_WORKERS=2
EXPOSE 8000
# On the port the service actually listens on (CITRUS_PORT), /health: 200 once it can plan.
HEALTHCHECK --interval=15s --timeout=5s --start-period=300s --retries=3 \
    CMD ["python3", "-c", "import os, sys, urllib.request as u; port = os.environ.get('CITRUS_PORT', '8000'); sys.exit(0 if u.urlopen(f'http://127.0.0.1:{port}/health', timeout=4).status == 200 else 1)"]
CMD ["citrus-planner", "serve"]
