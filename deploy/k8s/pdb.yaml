# A node drain keeps at least one replica serving.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: citrus-planner
  labels:
    app.kubernetes.io/name: citrus-planner
spec:
  minAvailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: citrus-planner
