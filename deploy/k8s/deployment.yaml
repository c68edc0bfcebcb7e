# The planning service as a fleet: every replica is one uvicorn process with a pool of
# CITRUS_WORKERS planning processes, stateless, so replicas scale it (hpa.yaml).
# Image: built from the repository's Dockerfile and pushed to your registry; set the name below
# (or `kubectl set image deployment/citrus-planner planner=REGISTRY/citrus-planner:TAG`).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: citrus-planner
  labels:
    app.kubernetes.io/name: citrus-planner
spec:
  replicas: 2
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: citrus-planner
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0      # a new replica is ready (its workers warm) before an old one goes
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: citrus-planner
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8000"
        prometheus.io/path: /metrics
    spec:
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true   # verifiable: the image's USER is numeric (10001)
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: citrus-planner
      containers:
        - name: planner
          image: citrus-planner:0.1.0
          imagePullPolicy: IfNotPresent
          ports:
            - name: http
              containerPort: 8000
          env:
            # the image's command takes every setting from CITRUS_* (docs/service.md)
            - name: CITRUS_HOST
              value: "0.0.0.0"
            - name: CITRUS_PORT
              value: "8000"
            - name: CITRUS_WORKERS       # = the CPU request: one planning process per core
              value: "2"
            - name: CITRUS_QUEUE_SIZE
              value: "8"
            - name: CITRUS_LOG_LEVEL
              value: info
          resources:
            requests:
              cpu: "2"
              memory: 768Mi     # ~300 MB a worker (numba, Pinocchio, coal) + the web process
            limits:
              cpu: "2"
              # a worker compiling the kernels at its start (a node whose CPU is unlike the
              # image builder's: numba's baked cache does not apply) peaks at ~600 MB
              memory: 1536Mi
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
            # numba's cache (/var/cache/citrus-planner/numba) must stay writable: on a CPU
            # unlike the build machine's the kernels compile again at start and are stored there
            readOnlyRootFilesystem: false
          # The socket opens within seconds; the workers warm up behind it (~1 s from the
          # image's numba cache, minutes when a new CPU makes them compile: 169 s for two
          # workers on a 2-core machine).
          startupProbe:           # holds the liveness probe off until the process answers
            httpGet:
              path: /livez
              port: http
            periodSeconds: 2
            failureThreshold: 30
          livenessProbe:          # 503 only when the pool could not start: restart it
            httpGet:
              path: /livez
              port: http
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          readinessProbe:         # 503 while warming up, with no worker, and while stopping
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 2
            timeoutSeconds: 2
            failureThreshold: 2
          lifecycle:
            preStop:              # let the endpoints drop this pod before SIGTERM arrives
              exec:
                command: ["sleep", "5"]
