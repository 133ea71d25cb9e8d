# ddm-server replicas: one data volume each (sessions and checkpoints live on it), the replica id
# r<ordinal> taken from the pod name (ddm-0 → r0, the prefix of every id the replica creates), gRPC
# probes on the plaintext health port (kubelet probes send no token and verify no TLS).
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: ddm
  namespace: ddm
spec:
  serviceName: ddm
  replicas: 3
  podManagementPolicy: Parallel
  selector:
    matchLabels:
      app: ddm
  template:
    metadata:
      labels:
        app: ddm
    spec:
      terminationGracePeriodSeconds: 60
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      containers:
        - name: ddm-server
          image: ddm:latest
          imagePullPolicy: IfNotPresent
          command: ["/bin/sh", "-c"]
          args:
            - >-
              exec ddm-server --replica_id="r${HOSTNAME##*-}"
              --listen=0.0.0.0:50051 --health_listen=0.0.0.0:50052 --data_dir=/data
              --tokens_file=/etc/ddm/tokens/tokens
              --workers="${WORKERS}" --checkpoint_every="${CHECKPOINT_EVERY}"
              --max_sessions="${MAX_SESSIONS}" --max_iterations="${MAX_ITERATIONS}"
              --max_vertices="${MAX_VERTICES}" --max_session_seconds="${MAX_SESSION_SECONDS}"
              --max_volume_bytes="${MAX_VOLUME_BYTES}" --max_storage_bytes="${MAX_STORAGE_BYTES}"
              --idle_ttl="${IDLE_TTL}"
          envFrom:
            - configMapRef:
                name: ddm-config
          ports:
            - name: grpc
              containerPort: 50051
            - name: health
              containerPort: 50052
          readinessProbe:
            grpc:
              port: 50052
            periodSeconds: 5
            failureThreshold: 2
          livenessProbe:
            grpc:
              port: 50052
            initialDelaySeconds: 30
            periodSeconds: 10
            failureThreshold: 6
          startupProbe:
            grpc:
              port: 50052
            periodSeconds: 5
            failureThreshold: 120
          resources:
            requests:
              cpu: "2"
              memory: 4Gi
            limits:
              cpu: "2"
              memory: 8Gi
          volumeMounts:
            - name: data
              mountPath: /data
            - name: tokens
              mountPath: /etc/ddm/tokens
              readOnly: true
      volumes:
        - name: tokens
          secret:
            secretName: ddm-tokens
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 50Gi
