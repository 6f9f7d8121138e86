# Agones Fleet for the dedicated server: `kubectl apply -f deploy/fleet.yaml`.
# The server reports Ready once its UDP port is bound and the map is loaded, sends Health every
# 2 s only while its tick loop is within budget and the SDK sidecar answers (so a stalled or
# overloaded server is replaced), watches its GameServer (Allocated applies the allocation's
# `deferred-engine/map` annotation; Shutdown drains), keeps the `players` List (player ids,
# capacity = max_players) and the `sessions` Counter (players + spectators) current, and calls
# Shutdown when it exits (after its countdown and final checkpoint). Needs the Agones feature
# gate CountsAndLists (Beta, on by default since Agones 1.41).
apiVersion: agones.dev/v1
kind: Fleet
metadata:
  name: deferred-engine
spec:
  replicas: 2
  scheduling: Packed
  # Scale down the emptiest servers first.
  priorities:
    - type: List
      key: players
      order: Ascending
  template:
    metadata:
      labels:
        app.kubernetes.io/name: deferred-engine
        # The server sets it to "false" while it drains (`agones.dev/sdk-` is the SDK's prefix);
        # deploy/allocation.yaml only picks servers where it is "true".
        agones.dev/sdk-accepting: "true"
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
      # The server sets the List's capacity to its max_players (16 by default) and the
      # Counter's to max_players + max_spectators at start; these are the same.
      lists:
        players:
          capacity: 16
          values: []
      counters:
        sessions:
          count: 0
          capacity: 24
      template:
        metadata:
          labels:
            app.kubernetes.io/name: deferred-engine
        spec:
          terminationGracePeriodSeconds: 30  # above the 10 s shutdown countdown
          containers:
            - name: server
              image: deferred-engine-server:latest
              imagePullPolicy: IfNotPresent
              args:
                - --orchestrator
                - agones
                - --bind
                - 0.0.0.0:4433
                - --metrics-addr
                - 0.0.0.0:9100
                - --state-dir
                - /var/lib/engine/state
                - --log-format
                - json
              ports:
                - name: metrics
                  containerPort: 9100
                  protocol: TCP
              readinessProbe:
                httpGet:
                  path: /readyz
                  port: metrics
                periodSeconds: 2
              resources:
                requests:
                  cpu: "1"
                  memory: 256Mi
                limits:
                  cpu: "2"
                  memory: 1Gi
