# docker compose up --build      ->  http://127.0.0.1:8000/docs
# One replica = one uvicorn process + a pool of planning workers sized to its CPUs. To scale
# past one machine's cores run more replicas behind a load balancer (the service keeps no
# state between requests); never raise uvicorn's own worker count on top of the pool.
services:
  planner:
    build: .
    image: citrus-planner:0.1.0
    command: ["citrus-planner", "serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "2"]
    ports:
      - "127.0.0.1:8000:8000"  # loopback only; publish on the robot's network deliberately
    environment:
      CITRUS_QUEUE_SIZE: "8"          # requests that may wait for a busy worker, then 503
      CITRUS_TIME_BUDGET_MS: "1000"   # default per-request budget (IK + planning loop)
      CITRUS_MAX_TIME_BUDGET_MS: "10000"
      CITRUS_MAX_BODY_BYTES: "1048576"
      CITRUS_LOG_LEVEL: "info"
    cpus: 2          # = --workers: one planning process per core
    mem_limit: 1g
    init: true       # a PID 1 that forwards SIGTERM and reaps
    stop_grace_period: 15s
    restart: unless-stopped
    # healthcheck: the image's HEALTHCHECK (GET /health, 200 once every worker is warm)
