# citrus-planner: the planning service in one container.
#   docker build -t citrus-planner .
#   docker run --rm -p 127.0.0.1:8000:8000 --cpus 2 citrus-planner
# One uvicorn process; its lifespan starts the pool of planning workers (--workers: size it to
# the CPUs the container gets). Settings: CITRUS_* environment variables (docs/service.md).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    NUMBA_CACHE_DIR=/home/planner/.cache/numba

RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin planner
WORKDIR /app

# The dependencies first, in their own layer: rebuilt only when pyproject.toml changes.
COPY pyproject.toml README.md ./
RUN python -c "import tomllib; print('\n'.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']))" \
        > /tmp/requirements.txt \
    && pip install -r /tmp/requirements.txt \
    && rm /tmp/requirements.txt

COPY app ./app
COPY examples ./examples
# The URDF and its TOML are package data (app/robots; robots/ at the top is a link to it).
RUN pip install --no-deps . \
    && mkdir -p "$NUMBA_CACHE_DIR" && chown -R planner:planner /home/planner

USER planner
# Compile the numba kernels into the image (and prove the robot loads): the workers' warm-up
# then only reads the cache. On a CPU unlike the build machine's numba recompiles at start
# (about 8 s; the health check's start period allows for it).
RUN citrus-planner plan examples/paper_table6.json --compact > /dev/null \
    && citrus-planner plan examples/small_tree.json --compact > /dev/null

EXPOSE 8000
HEALTHCHECK --interval=15s --timeout=5s --start-period=120s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=4).status == 200 else 1)"]
CMD ["citrus-planner", "serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "2"]
