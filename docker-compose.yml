# docker compose up --build      ->  http://127.0.0.1:8000/docs
# One replica = one uvicorn process + a pool of planning workers sized to its CPUs. To scale
# past one machine's cores run more replicas behind a load balancer (deploy/compose.fleet.yml;
# the service keeps no state between requests); never raise uvicorn's own worker count on top
# of the pool.
services:
  planner:
    build: .
    image: ${PLANNER_IMAGE:-citrus-planner:0.1.0}
    # no command: the image's `citrus-planner serve` takes every setting from CITRUS_* below
    ports:
      - "127.0.0.1:8000:8000"  # loopback only; publish on the robot's network deliberately
    environment:
      CITRUS_HOST: "0.0.0.0"          # inside the container; the published port stays loopback
      CITRUS_PORT: "8000"
      CITRUS_WORKERS: "2"             # = cpus: one planning process per core
      CITRUS_QUEUE_SIZE: "8"          # requests that may wait for a busy worker, then 503
      CITRUS_TIME_BUDGET_MS: "1000"   # default per-request budget (IK + planning loop)
      CITRUS_MAX_TIME_BUDGET_MS: "10000"
      CITRUS_MAX_BODY_BYTES: "1048576"
      CITRUS_LOG_LEVEL: "info"
    cpus: 2
    mem_limit: 1g
    init: true       # a PID 1 that forwards SIGTERM and reaps
    stop_grace_period: 15s
    restart: unless-stopped
    # healthcheck: the image's HEALTHCHECK (GET /health on CITRUS_PORT, 200 once it can plan)
