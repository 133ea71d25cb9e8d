# Examples only — create the real ones with kubectl, never commit them:
#   kubectl -n ddm create secret tls ddm-tls --cert=server.pem --key=server.key
#   kubectl -n ddm create secret generic ddm-tokens --from-file=tokens=./tokens
# ddm-tls terminates TLS at the gateway; ddm-tokens ("<token> <owner-id> [name]" lines) is read by every
# replica (--tokens_file).
apiVersion: v1
kind: Secret
metadata:
  name: ddm-tokens
  namespace: ddm
type: Opaque
stringData:
  tokens: |
    replace-me-with-a-long-random-token example-user
---
apiVersion: v1
kind: Secret
metadata:
  name: ddm-tls
  namespace: ddm
type: kubernetes.io/tls
stringData:
  tls.crt: "replace with the PEM certificate chain"
  tls.key: "replace with the PEM private key"
