# One stable address for the fleet; kube-proxy spreads the connections over the ready pods.
apiVersion: v1
kind: Service
metadata:
  name: citrus-planner
  labels:
    app.kubernetes.io/name: citrus-planner
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: citrus-planner
  ports:
    - name: http
      port: 80
      targetPort: http
