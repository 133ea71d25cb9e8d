"""ddm.v1: segmentation_pb2 (messages) and segmentation_pb2_grpc (the service), generated."""
