#!/usr/bin/env bash
# Build the image and run it, as an operator would, on a machine where no image registry is
# reachable (only Debian's packages and PyPI): docs/deployment.md.
#
#   sudo deploy/test-image.sh            # as root; takes minutes (the first build ~10)
#
# 1. installs docker.io, docker-compose and mmdebstrap when missing;
# 2. starts its own dockerd (own data and exec dirs, own socket) unless one already answers;
# 3. builds a stand-in for the Dockerfile's base (python:3.11-slim) from Debian bookworm
#    packages (python3.11, python3-venv, python3-pip) and tags it with the base's name, unless an
#    image of that name is already there;
# 4. builds the image, runs it with a non-default CITRUS_PORT, waits for the HEALTHCHECK to say
#    healthy, checks /livez, /readyz and /metrics, plans examples/paper_table6.json once;
# 5. does the same with docker-compose.yml;
# 6. starts deploy/compose.fleet.yml (2 replicas behind nginx, whose Debian base gets a
#    stand-in too) and plans 20 times through the balancer;
# 7. removes its containers (and stops the dockerd it started). Images stay, for the next run.
#
# Every port is published on 127.0.0.1 only. Prints the timings and the image's size.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)

IMAGE=${IMAGE:-citrus-planner:test}
BASE=$(awk 'toupper($1) == "FROM" {print $2; exit}' Dockerfile)
PORT=${PORT:-18080}             # host port of the container (loopback only)
CONTAINER_PORT=8123             # CITRUS_PORT inside: not the default, so it must be obeyed
COMPOSE_PORT=8000               # docker-compose.yml publishes 127.0.0.1:8000
DATA_ROOT=${DATA_ROOT:-/var/lib/citrus-docker}
EXEC_ROOT=/run/citrus-docker
WAIT_S=${WAIT_S:-600}           # longest wait for a container to become healthy
NAME=citrus-planner-test-$$
WORK=$(mktemp -d)
STARTED_DOCKERD=""

say() { printf '\n== %s (%s)\n' "$*" "$(date -u +%H:%M:%S)"; }
elapsed() { echo $(( $(date +%s) - $1 )); }

cleanup() {
    set +e
    docker rm -f "$NAME" >/dev/null 2>&1
    if [ -n "${COMPOSE:-}" ]; then
        $COMPOSE -p citrus-planner-test down --remove-orphans >/dev/null 2>&1
        $COMPOSE -f deploy/compose.fleet.yml -p citrus-fleet-test down --remove-orphans >/dev/null 2>&1
    fi
    if [ -n "$STARTED_DOCKERD" ]; then
        kill "$STARTED_DOCKERD" 2>/dev/null
        for _ in $(seq 1 30); do kill -0 "$STARTED_DOCKERD" 2>/dev/null || break; sleep 1; done
    fi
    rm -rf "$WORK"
}
trap cleanup EXIT

if [ "$(id -u)" -ne 0 ]; then
    echo "deploy/test-image.sh: run it as root (it installs packages and starts dockerd)" >&2
    exit 2
fi

# -- 1. tools -----------------------------------------------------------------------------------
need=()
command -v dockerd >/dev/null || need+=(docker.io)
command -v docker-compose >/dev/null || docker compose version >/dev/null 2>&1 || need+=(docker-compose)
command -v mmdebstrap >/dev/null || need+=(mmdebstrap)
command -v curl >/dev/null || need+=(curl)
if [ ${#need[@]} -gt 0 ]; then
    say "installing ${need[*]}"
    apt-get update
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${need[@]}"
fi

# -- 2. a Docker engine -------------------------------------------------------------------------
if ! docker info >/dev/null 2>&1; then
    export DOCKER_HOST=unix://$EXEC_ROOT/docker.sock
    if ! docker info >/dev/null 2>&1; then
        say "starting dockerd (data in $DATA_ROOT)"
        mkdir -p "$DATA_ROOT" "$EXEC_ROOT"
        dockerd --data-root "$DATA_ROOT" --exec-root "$EXEC_ROOT/exec" \
            --pidfile "$EXEC_ROOT/dockerd.pid" -H "$DOCKER_HOST" >"$EXEC_ROOT/dockerd.log" 2>&1 &
        STARTED_DOCKERD=$!
        for _ in $(seq 1 60); do docker info >/dev/null 2>&1 && break; sleep 1; done
        docker info >/dev/null || { tail -20 "$EXEC_ROOT/dockerd.log"; exit 1; }
    fi
fi
if docker compose version >/dev/null 2>&1; then COMPOSE="docker compose"; else COMPOSE=docker-compose; fi
docker version --format 'engine {{.Server.Version}}, client {{.Client.Version}}'

# -- 3. the stand-in base -----------------------------------------------------------------------
if docker image inspect "$BASE" >/dev/null 2>&1; then
    say "base $BASE already present (docker image rm $BASE to rebuild the stand-in)"
else
    say "building a stand-in for $BASE from Debian bookworm packages"
    t=$(date +%s)
    hooks=()
    # A machine whose HTTPS goes through an inspecting proxy has its CA in the host's store;
    # the stand-in trusts the same store, so pip in the build can reach PyPI there too.
    if [ -d /usr/local/share/ca-certificates ] && ls /usr/local/share/ca-certificates/*.crt >/dev/null 2>&1; then
        hooks+=(--customize-hook='mkdir -p "$1/usr/local/share/ca-certificates"'
                --customize-hook='cp /usr/local/share/ca-certificates/*.crt "$1/usr/local/share/ca-certificates/"'
                --customize-hook='chroot "$1" update-ca-certificates')
    fi
    mmdebstrap --variant=apt --format=tar \
        --include=ca-certificates,python3.11,python3-venv,python3-pip \
        "${hooks[@]}" \
        --customize-hook='rm -rf "$1"/var/lib/apt/lists/* "$1"/var/cache/apt/*.bin' \
        bookworm "$WORK/base.tar"
    # pip of Debian's python3-pip reads certifi unless told to use the system store
    docker import \
        --change 'ENV LANG=C.UTF-8 PIP_CERT=/etc/ssl/certs/ca-certificates.crt' \
        --change 'CMD ["python3"]' \
        "$WORK/base.tar" "$BASE"
    rm -f "$WORK/base.tar"
    echo "stand-in base built in $(elapsed "$t") s: $(docker image inspect -f '{{.Size}}' "$BASE" | awk '{printf "%.0f MB", $1/1e6}')"
fi

# -- 4. the image, run alone --------------------------------------------------------------------
say "building $IMAGE"
t=$(date +%s)
# host network for the build: pip and apt reach their registries the way this machine does
docker build --network host -t "$IMAGE" .
echo "image built in $(elapsed "$t") s"
docker image inspect -f '{{.Size}}' "$IMAGE" | awk '{printf "image size: %.0f MB\n", $1/1e6}'
docker history --format '{{.Size}}\t{{.CreatedBy}}' "$IMAGE" | cut -c1-110 | head -12

wait_healthy() {  # container, timeout_s
    local t0 status
    t0=$(date +%s)
    while :; do
        status=$(docker inspect -f '{{.State.Health.Status}}' "$1" 2>/dev/null || echo gone)
        case $status in
            healthy) echo "$1 healthy after $(elapsed "$t0") s"; return 0 ;;
            gone) echo "$1 is gone"; return 1 ;;
        esac
        if [ "$(elapsed "$t0")" -gt "$2" ]; then
            echo "$1 not healthy after $2 s (status $status)"; docker logs --tail 40 "$1"; return 1
        fi
        sleep 2
    done
}

check_service() {  # base url
    local url=$1
    echo "GET /livez:  $(curl -s -o /dev/null -w '%{http_code}' "$url/livez")"
    echo "GET /readyz: $(curl -s -o /dev/null -w '%{http_code}' "$url/readyz")"
    echo "GET /docs assets: $(curl -s -o /dev/null -w '%{http_code}' "$url/docs")" \
        "$(curl -s -o /dev/null -w '%{http_code}' "$url/docs/static/swagger-ui/swagger-ui-bundle.js")"
    curl -sf "$url/metrics" | grep -E '^citrus_planner_(pool_workers|pool_ready|build_info)' || true
    local t0 body
    t0=$(date +%s%N)
    body=$(curl -sf "$url/v1/plan" -H 'content-type: application/json' -d @examples/paper_table6.json)
    echo "POST /v1/plan (paper_table6): $(( ($(date +%s%N) - t0) / 1000000 )) ms," \
        "$(printf '%s' "$body" | python3 -c 'import json, sys; r = json.load(sys.stdin); print(r["status"], r["metrics"]["iterations"], "iterations,", len(r["waypoints"]), "waypoints")')"
    printf '%s' "$body" | python3 -c 'import json, sys; sys.exit(json.load(sys.stdin)["status"] != "reached")'
}

say "running $IMAGE with CITRUS_PORT=$CONTAINER_PORT on 127.0.0.1:$PORT"
t=$(date +%s)
docker run -d --name "$NAME" --cpus 2 --memory 1g --init \
    -e CITRUS_PORT=$CONTAINER_PORT -p 127.0.0.1:$PORT:$CONTAINER_PORT "$IMAGE" >/dev/null
for _ in $(seq 1 60); do  # the socket opens at once; /readyz says 503 until the pool is warm
    code=$(curl -s -o /dev/null -w '%{http_code}' "http://127.0.0.1:$PORT/readyz" || true)
    [ "$code" != "000" ] && break
    sleep 0.5
done
echo "first answer of /readyz after $(elapsed "$t") s: HTTP $code"
wait_healthy "$NAME" "$WAIT_S"
echo "user: $(docker exec "$NAME" id -u):$(docker exec "$NAME" id -g)"
check_service "http://127.0.0.1:$PORT"
echo "start-up lines:"; docker logs "$NAME" 2>&1 | grep -E '"event":"(starting|warmup_start|ready)"' || true
docker stop -t 15 "$NAME" >/dev/null
echo "shutdown lines:"; docker logs "$NAME" 2>&1 | grep -E '"event":"(stopping|stopped)"' || true
docker rm "$NAME" >/dev/null

# -- 5. the compose file ------------------------------------------------------------------------
say "docker-compose.yml ($COMPOSE)"
port_taken() { (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; }
for p in $COMPOSE_PORT 8080; do  # the compose files publish these; say so rather than fail late
    if port_taken "$p"; then echo "127.0.0.1:$p is taken by another process: stop it first" >&2; exit 1; fi
done
t=$(date +%s)
PLANNER_IMAGE=$IMAGE $COMPOSE -p citrus-planner-test up -d --no-build
cid=$($COMPOSE -p citrus-planner-test ps -q planner)
wait_healthy "$cid" "$WAIT_S"
check_service "http://127.0.0.1:$COMPOSE_PORT"
$COMPOSE -p citrus-planner-test down
echo "compose: up, healthy, planned and down in $(elapsed "$t") s"

# -- 6. the fleet: 2 replicas behind nginx ------------------------------------------------------
NGINX_BASE=$(awk 'toupper($1) == "FROM" {print $2; exit}' deploy/nginx/Dockerfile)
if ! docker image inspect "$NGINX_BASE" >/dev/null 2>&1; then
    say "building a stand-in for $NGINX_BASE from Debian bookworm packages"
    mmdebstrap --variant=apt --format=tar --include=ca-certificates \
        --customize-hook='rm -rf "$1"/var/lib/apt/lists/* "$1"/var/cache/apt/*.bin' \
        bookworm "$WORK/debian.tar"
    docker import --change 'CMD ["bash"]' "$WORK/debian.tar" "$NGINX_BASE"
    rm -f "$WORK/debian.tar"
fi
say "deploy/compose.fleet.yml: 2 replicas behind nginx on 127.0.0.1:8080"
t=$(date +%s)
docker build --network host -t citrus-planner-nginx:test deploy/nginx
FLEET="$COMPOSE -f deploy/compose.fleet.yml -p citrus-fleet-test"
export PLANNER_IMAGE=$IMAGE BALANCER_IMAGE=citrus-planner-nginx:test
$FLEET up -d --no-build --scale planner=2
# every replica ready, each asked directly: through nginx, /readyz answers 200 as soon as one
# is, and a replica that answered 503 while warming is skipped for nginx's fail_timeout (10 s)
for i in 1 2; do
    for _ in $(seq 1 $((WAIT_S / 2))); do
        $FLEET exec -T --index="$i" planner python -c "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=2).status == 200 else 1)" \
            >/dev/null 2>&1 && break
        sleep 2
    done
done
sleep 11  # nginx's fail_timeout: a replica skipped during its warm-up is tried again
for _ in $(seq 1 $((WAIT_S / 2))); do
    [ "$(curl -s -o /dev/null -w '%{http_code}' http://127.0.0.1:8080/readyz)" = 200 ] && break
    sleep 2
done
ok=0
for _ in $(seq 1 20); do
    curl -sf http://127.0.0.1:8080/v1/plan -H 'content-type: application/json' \
        -d @examples/paper_table6.json | grep -q '"status":"reached"' && ok=$((ok + 1))
done
echo "fleet: $ok of 20 plans reached through nginx"
echo "fleet: answers per replica (nginx's upstream_addr):"
$FLEET logs --no-color balancer 2>/dev/null | grep -o '"uri":"/v1/plan".*"upstream":"[^"]*"' \
    | grep -o '"upstream":"[^"]*"' | sort | uniq -c
replicas=$($FLEET logs --no-color balancer 2>/dev/null | grep '"uri":"/v1/plan"' \
    | grep -o '"upstream":"[^"]*"' | sort -u | wc -l)
$FLEET down --remove-orphans
echo "fleet: up, balanced over $replicas replicas and down in $(elapsed "$t") s"
[ "$ok" -eq 20 ] && [ "$replicas" -ge 2 ]

say "deploy/test-image.sh: all passed"
