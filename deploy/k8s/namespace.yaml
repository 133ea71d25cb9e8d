# The namespace of the ddm deployment.
apiVersion: v1
kind: Namespace
metadata:
  name: ddm
