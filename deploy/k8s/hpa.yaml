# Planning is CPU-bound (each worker keeps one core busy while it plans), so CPU utilisation
# of the request (2 cores a pod) is the load signal.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: citrus-planner
  labels:
    app.kubernetes.io/name: citrus-planner
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: citrus-planner
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleUp:
      stabilizationWindowSeconds: 30    # a new pod is ready in seconds from the image's cache
    scaleDown:
      stabilizationWindowSeconds: 300
