"""Generated Protobuf and gRPC modules of ddm's wire protocol (ddm.v1), built by setup.py."""
