"""The ddm Python client: `pip install ./client/python` (into a venv made with
--system-site-packages, so that Debian's python3-grpcio, python3-protobuf and python3-numpy serve
it; nothing is downloaded).

The gRPC stubs are generated as the package builds, from the repository's proto/ (or
$DDM_PROTO_DIR) with the system's protoc and grpc_python_plugin (Debian's protobuf-compiler and
protobuf-compiler-grpc: the same compiler as the C++ build, so the stubs match the Protobuf
runtime of python3-protobuf).
"""
import os
import shutil
import subprocess

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = os.path.dirname(os.path.abspath(__file__))
PROTO_DIR = os.environ.get("DDM_PROTO_DIR", os.path.join(HERE, "..", "..", "proto"))
PROTOS = ["ddm/v1/segmentation.proto"]


class BuildWithStubs(build_py):
    """Generates ddm/v1/segmentation_pb2{,_grpc}.py into the build tree, then builds."""

    def run(self):
        super().run()
        protoc = shutil.which("protoc")
        plugin = shutil.which("grpc_python_plugin")
        if protoc is None or plugin is None:
            raise RuntimeError("ddm-client needs protoc and grpc_python_plugin (Debian: "
                               "protobuf-compiler protobuf-compiler-grpc)")
        for proto in PROTOS:
            if not os.path.exists(os.path.join(PROTO_DIR, proto)):
                raise RuntimeError("ddm-client: %s not found under %s (set DDM_PROTO_DIR)" %
                                   (proto, PROTO_DIR))
        subprocess.check_call([protoc, "--proto_path=" + PROTO_DIR,
                               "--python_out=" + self.build_lib,
                               "--grpc_python_out=" + self.build_lib,
                               "--plugin=protoc-gen-grpc_python=" + plugin] + PROTOS)


setup(
    name="ddm-client",
    version="0.1.0",
    description="Python client of ddm-server (Delaunay deformable models as a service)",
    packages=["ddm_client", "ddm", "ddm.v1"],
    python_requires=">=3.9",
    install_requires=["grpcio", "protobuf", "numpy"],
    cmdclass={"build_py": BuildWithStubs},
)
