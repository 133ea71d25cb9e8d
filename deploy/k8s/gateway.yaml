# The gateway: nginx terminates TLS and routes every call that names a volume or session (the
# x-ddm-route header ddm::client sends) to the replica that owns it; calls without a route go to
# any ready replica. Scale the StatefulSet → add its routes and re-render this ConfigMap with
# (tests/deploy checks that the embedded configuration is exactly this command's output):
# render-command: deploy/nginx/render_gateway.py --listen 8443 --replica r0=ddm-0.ddm.ddm.svc.cluster.local:50051 --replica r1=ddm-1.ddm.ddm.svc.cluster.local:50051 --replica r2=ddm-2.ddm.ddm.svc.cluster.local:50051 --any ddm.ddm.svc.cluster.local:50051 --resolver kube-dns.kube-system.svc.cluster.local --tls_cert /etc/nginx/tls/tls.crt --tls_key /etc/nginx/tls/tls.key
apiVersion: v1
kind: ConfigMap
metadata:
  name: ddm-gateway
  namespace: ddm
data:
  nginx.conf: |
    # ddm gateway: nginx routes each gRPC call to the ddm-server replica that owns the volume or
    # session it names. Volume and session ids begin with their replica's id ("r1-s-…"); ddm::client
    # sends that prefix in the `x-ddm-route` header; calls without it (uploads, lists) go to any
    # replica. Never retried elsewhere: another replica would only answer NOT_FOUND.
    # Rendered by deploy/nginx/render_gateway.py — the same template for Kubernetes and the tests.

    events {
      worker_connections 1024;
    }

    http {
      log_format ddm '$remote_addr $request_uri route="$http_x_ddm_route" '
                     'upstream=$upstream_addr status=$status';
      access_log /dev/stdout ddm;
      resolver kube-dns.kube-system.svc.cluster.local valid=10s;

      # x-ddm-route → the owning replica; no header → any replica.
      map $http_x_ddm_route $ddm_backend {
        default ddm.ddm.svc.cluster.local:50051;
        r0 ddm-0.ddm.ddm.svc.cluster.local:50051;
        r1 ddm-1.ddm.ddm.svc.cluster.local:50051;
        r2 ddm-2.ddm.ddm.svc.cluster.local:50051;
      }

      server {
        listen 8443 ssl http2;
        ssl_certificate /etc/nginx/tls/tls.crt;
        ssl_certificate_key /etc/nginx/tls/tls.key;
        # Uploads stream in 1 MiB messages: no body size limit at the gateway (the server has its own).
        client_max_body_size 0;
        client_body_timeout 1h;
        # Snapshot streams can be quiet for a long time (a slow iteration, a queued session).
        grpc_read_timeout 1h;
        grpc_send_timeout 1h;
        grpc_socket_keepalive on;
        location / {
          grpc_pass grpc://$ddm_backend;
          grpc_next_upstream off;
        }
      }
    }
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: ddm-gateway
  namespace: ddm
spec:
  replicas: 2
  selector:
    matchLabels:
      app: ddm-gateway
  template:
    metadata:
      labels:
        app: ddm-gateway
    spec:
      containers:
        - name: nginx
          image: nginx:1.25
          ports:
            - name: grpcs
              containerPort: 8443
          readinessProbe:
            tcpSocket:
              port: 8443
            periodSeconds: 5
          livenessProbe:
            tcpSocket:
              port: 8443
            periodSeconds: 10
          resources:
            requests:
              cpu: 250m
              memory: 128Mi
            limits:
              cpu: "1"
              memory: 256Mi
          volumeMounts:
            - name: conf
              mountPath: /etc/nginx/nginx.conf
              subPath: nginx.conf
              readOnly: true
            - name: tls
              mountPath: /etc/nginx/tls
              readOnly: true
      volumes:
        - name: conf
          configMap:
            name: ddm-gateway
        - name: tls
          secret:
            secretName: ddm-tls
---
apiVersion: v1
kind: Service
metadata:
  name: ddm-gateway
  namespace: ddm
spec:
  type: LoadBalancer
  selector:
    app: ddm-gateway
  ports:
    - name: grpcs
      port: 443
      targetPort: grpcs
