# Prometheus scraping of the servers' /metrics (port `metrics`, 9100, in every GameServer pod):
# a headless Service naming the pods (for service discovery and dashboards), and a PodMonitor for
# the Prometheus Operator (monitoring.coreos.com/v1; needs its CRDs installed). Each pod is scraped
# on its own: the metrics are per game server. `kubectl apply -f deploy/monitoring.yaml`.
apiVersion: v1
kind: Service
metadata:
  name: deferred-engine-metrics
  labels:
    app.kubernetes.io/name: deferred-engine
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: deferred-engine
  ports:
    - name: metrics
      port: 9100
      targetPort: metrics
      protocol: TCP
---
apiVersion: monitoring.coreos.com/v1
kind: PodMonitor
metadata:
  name: deferred-engine
  labels:
    app.kubernetes.io/name: deferred-engine
spec:
  selector:
    matchLabels:
      app.kubernetes.io/name: deferred-engine
  podMetricsEndpoints:
    - port: metrics
      path: /metrics
      interval: 15s
