# FleetAutoscaler for deploy/fleet.yaml: keeps 2 Ready (unallocated) servers in reserve, between 2
# and 20 servers in all. `kubectl apply -f deploy/autoscaler.yaml`.
apiVersion: autoscaling.agones.dev/v1
kind: FleetAutoscaler
metadata:
  name: deferred-engine-autoscaler
spec:
  fleetName: deferred-engine
  policy:
    type: Buffer
    buffer:
      bufferSize: 2
      minReplicas: 2
      maxReplicas: 20
  sync:
    type: FixedInterval
    fixedInterval:
      seconds: 30
