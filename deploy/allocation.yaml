# Allocating a server for a match: `kubectl create -f deploy/allocation.yaml -o yaml`.
# Selectors are tried in order: first an Allocated server of the fleet that still has room in
# its `players` List (a match being filled), then a Ready one. Both require the server to be
# accepting (it sets `agones.dev/sdk-accepting=false` while it drains). Among candidates, the
# fullest `players` List wins (Packed), so partly-full servers fill first. The annotation asks the
# server for a map: `default` (the embedded arena) or a .glb/.gltf file name in its maps
# directory; it is read when the server becomes Allocated.
apiVersion: allocation.agones.dev/v1
kind: GameServerAllocation
metadata:
  generateName: deferred-engine-match-
spec:
  scheduling: Packed
  selectors:
    - matchLabels:
        agones.dev/fleet: deferred-engine
        agones.dev/sdk-accepting: "true"
      gameServerState: Allocated
      lists:
        players:
          minAvailable: 1
    - matchLabels:
        agones.dev/fleet: deferred-engine
        agones.dev/sdk-accepting: "true"
      gameServerState: Ready
      lists:
        players:
          minAvailable: 1
  priorities:
    - type: List
      key: players
      order: Descending
  metadata:
    annotations:
      deferred-engine/map: default
