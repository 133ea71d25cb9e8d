#!/usr/bin/python3
"""Segments a synthetic sphere through a running ddm-server with the Python stubs.

Generates a noisy ball phantom (pure Python, no numpy), uploads it as RAW int16 in 1 MiB chunks
with its SHA-256, creates a session from one seed, streams the snapshots (one progress line
each), fetches the result and prints the Dice coefficient against the phantom's truth.

    /usr/bin/python3 client/python/segment_phantom.py --server 127.0.0.1:50051 \
        --stubs build/release/client/python

Exit status 0 when the Dice coefficient reaches --min_dice (default 0.95).
Uses Debian's python3-grpcio and python3-protobuf; the stubs come from the same .proto files as
the C++ code (system protoc + /usr/bin/grpc_python_plugin; see client/CMakeLists.txt).
"""
import argparse
import hashlib
import random
import struct
import sys


def phantom(n, noise, seed=1):
    """A ball of radius 0.3 n (intensity 180) in background 40, with Gaussian noise."""
    rng = random.Random(seed)
    c, r = (n - 1) / 2.0, 0.3 * n
    voxels, truth = [], []
    for k in range(n):
        for j in range(n):
            for i in range(n):
                inside = (i - c) ** 2 + (j - c) ** 2 + (k - c) ** 2 < r * r
                truth.append(1 if inside else 0)
                voxels.append(int(round((180 if inside else 40) + rng.gauss(0, noise))))
    return voxels, truth


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--server", default="127.0.0.1:50051")
    parser.add_argument("--stubs", required=True, help="directory of the generated stubs")
    parser.add_argument("--size", type=int, default=40)
    parser.add_argument("--min_dice", type=float, default=0.95)
    args = parser.parse_args()
    sys.path.insert(0, args.stubs)
    import grpc  # pylint: disable=import-outside-toplevel
    from ddm.v1 import segmentation_pb2 as pb  # pylint: disable=import-outside-toplevel
    from ddm.v1 import segmentation_pb2_grpc as rpc  # pylint: disable=import-outside-toplevel

    n = args.size
    voxels, truth = phantom(n, 15.0)
    payload = struct.pack("<%dh" % len(voxels), *voxels)
    limit = 256 * 1024 * 1024
    channel = grpc.insecure_channel(args.server, options=[
        ("grpc.max_receive_message_length", limit), ("grpc.max_send_message_length", limit)])
    stub = rpc.SegmentationServiceStub(channel)

    def upload():
        header = pb.UploadHeader(format=pb.VOLUME_FORMAT_RAW, pixel_type=pb.PIXEL_TYPE_INT16,
                                 total_bytes=len(payload),
                                 sha256=hashlib.sha256(payload).digest(), name="python phantom",
                                 grid=pb.Grid(size=[n, n, n], spacing=[1, 1, 1]))
        yield pb.UploadVolumeRequest(header=header)
        for at in range(0, len(payload), 1 << 20):
            yield pb.UploadVolumeRequest(chunk=payload[at:at + (1 << 20)])

    volume = stub.UploadVolume(upload(), timeout=60)
    c = (n - 1) / 2.0
    session = stub.CreateSession(pb.CreateSessionRequest(
        volume_id=volume.volume_id, name="python example",
        seeds=[pb.Seed(center=pb.Vec3(x=c + 1, y=c - 2, z=c), radius=n / 10.0, label=1)]),
        timeout=60)
    print("session", session.session_id, "on", volume.volume_id)
    last = None
    for snap in stub.Evolve(pb.EvolveRequest(session_id=session.session_id,
                                             snapshots=pb.SnapshotOptions(stats_only=True))):
        volumes = " ".join("label %d: %.0f mm3" % (l.label, l.volume) for l in snap.labels)
        print("iteration %d  %d vertices  %s" % (snap.iteration, snap.num_vertices, volumes))
        last = snap
    labels = bytearray()
    header = None
    for chunk in stub.GetResult(pb.GetResultRequest(session_id=session.session_id,
                                                    skip_mesh=True), timeout=60):
        if chunk.HasField("labels_header"):
            header = chunk.labels_header
        elif chunk.WhichOneof("part") == "labels_chunk":
            labels += chunk.labels_chunk
    if header is None or hashlib.sha256(labels).digest() != header.sha256:
        print("result: missing or corrupt label image", file=sys.stderr)
        return 1
    if header.pixel_type != pb.PIXEL_TYPE_UINT8 or len(labels) != n * n * n:
        print("result: unexpected label image", file=sys.stderr)
        return 1
    both = sum(1 for a, b in zip(labels, truth) if a == 1 and b == 1)
    dice = 2.0 * both / (sum(1 for a in labels if a == 1) + sum(truth))
    state = pb.SessionState.Name(last.state)
    print("final: %s after %d iterations, Dice %.4f" % (state, last.iteration, dice))
    return 0 if dice >= args.min_dice and last.final else 1


if __name__ == "__main__":
    sys.exit(main())
