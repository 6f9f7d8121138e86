# Deliberately broken (deploy_check's own test): a misspelt field, a list capacity past the
# CRD's maximum, and an autoscaler for a fleet that does not exist.
apiVersion: agones.dev/v1
kind: Fleet
metadata:
  name: broken
spec:
  replica: 2
  template:
    spec:
      ports:
        - name: game
          containerPort: 4433
      lists:
        players:
          capacity: 5000
      counters:
        sessions:
          capacity: 10
      template:
        spec:
          containers:
            - name: server
              image: x
---
apiVersion: autoscaling.agones.dev/v1
kind: FleetAutoscaler
metadata:
  name: broken-autoscaler
spec:
  fleetName: nowhere
  policy:
    type: Buffer
    buffer:
      bufferSize: 2
      maxReplicas: 5
