# Agones Fleet for the dedicated server: `kubectl apply -f deploy/fleet.yaml`.
# The server reports Ready once its UDP port is bound and the map is loaded, sends Health every
# 2 s only while its tick loop is within budget (so a stalled or overloaded server is replaced),
# and Shutdown when it exits (after its countdown and final checkpoint).
apiVersion: agones.dev/v1
kind: Fleet
metadata:
  name: deferred-engine
spec:
  replicas: 2
  scheduling: Packed
  template:
    spec:
      ports:
        - name: game
          portPolicy: Dynamic
          containerPort: 4433
          protocol: UDP
      health:
        initialDelaySeconds: 10
        periodSeconds: 5
        failureThreshold: 3
      sdkServer:
        logLevel: Info
      template:
        spec:
          terminationGracePeriodSeconds: 30  # above the 10 s shutdown countdown
          containers:
            - name: server
              image: deferred-engine-server:latest
              imagePullPolicy: IfNotPresent
              resources:
                requests:
                  cpu: "1"
                  memory: 256Mi
                limits:
                  cpu: "2"
                  memory: 1Gi
