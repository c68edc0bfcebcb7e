# N replicas of the service behind nginx (docs/deployment.md):
#   docker compose -f deploy/compose.fleet.yml up --build --scale planner=3
#   -> http://127.0.0.1:8080  (the balancer; the replicas publish no port of their own)
# One replica = one uvicorn process + a pool of CITRUS_WORKERS planners on as many CPUs.
services:
  planner:
    build: ..
    image: ${PLANNER_IMAGE:-citrus-planner:0.1.0}
    environment:
      CITRUS_HOST: "0.0.0.0"
      CITRUS_PORT: "8000"
      CITRUS_WORKERS: "1"             # = cpus below
      CITRUS_QUEUE_SIZE: "4"
      CITRUS_LOG_LEVEL: "info"
    cpus: 1
    mem_limit: 768m
    init: true
    stop_grace_period: 15s
    restart: unless-stopped
    deploy:
      replicas: 2                     # `--scale planner=N` overrides it
  balancer:
    build: nginx
    image: ${BALANCER_IMAGE:-citrus-planner-nginx:0.1.0}
    depends_on:
      - planner
    ports:
      - "127.0.0.1:8080:8080"         # loopback only; publish on the robot's network deliberately
    restart: unless-stopped
