# Headless service: stable DNS names ddm-<n>.ddm.ddm.svc.cluster.local for the gateway's routes,
# and ddm.ddm.svc.cluster.local (all ready replicas) for calls without a route.
apiVersion: v1
kind: Service
metadata:
  name: ddm
  namespace: ddm
spec:
  clusterIP: None
  selector:
    app: ddm
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
