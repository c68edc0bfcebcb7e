# The load balancer of deploy/compose.fleet.yml: Debian's nginx with the project's template
# (nginx.conf.template, the same file the balancing test runs). Debian's package rather than
# an nginx image, so it builds wherever Debian's archive is reachable.
FROM debian:bookworm-slim
RUN apt-get update \
    && apt-get install -y --no-install-recommends nginx gettext-base \
    && rm -rf /var/lib/apt/lists/* \
    && mkdir -p /var/lib/citrus-nginx
COPY nginx.conf.template /etc/nginx/citrus-planner.conf.template
# UPSTREAM_SERVERS: Docker's DNS gives every replica of the service `planner`; nginx resolves
# the name once at start, so start it after the replicas exist (depends_on).
ENV LISTEN=8080 \
    RUN_DIR=/var/lib/citrus-nginx \
    ACCESS_LOG=/dev/stdout \
    UPSTREAM_SERVERS="        server planner:8000 max_fails=1 fail_timeout=10s;"
EXPOSE 8080
STOPSIGNAL SIGQUIT
CMD ["sh", "-c", "envsubst '${LISTEN} ${UPSTREAM_SERVERS} ${RUN_DIR} ${ACCESS_LOG}' < /etc/nginx/citrus-planner.conf.template > /etc/nginx/nginx.conf && exec nginx -g 'daemon off;'"]
