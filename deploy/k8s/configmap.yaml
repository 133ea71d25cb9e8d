# ddm-server's flags (see `ddm-server --help`); the StatefulSet passes them as arguments.
apiVersion: v1
kind: ConfigMap
metadata:
  name: ddm-config
  namespace: ddm
data:
  WORKERS: "2"
  CHECKPOINT_EVERY: "10"
  MAX_SESSIONS: "64"
  MAX_ITERATIONS: "20000"
  MAX_VERTICES: "2000000"
  MAX_SESSION_SECONDS: "14400"
  MAX_VOLUME_BYTES: "2147483648"
  MAX_STORAGE_BYTES: "34359738368"
  IDLE_TTL: "604800"
