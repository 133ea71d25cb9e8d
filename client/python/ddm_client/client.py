"""The client: uploads (files or numpy arrays, content-addressed by SHA-256), sessions, the
evolution's stream and results as numpy arrays."""
import dataclasses
import hashlib
import os
from typing import Callable, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import grpc
import numpy as np
from google.protobuf import json_format

from ddm.v1 import segmentation_pb2 as pb
from ddm.v1 import segmentation_pb2_grpc as rpc

_CHUNK = 1 << 20
_FORMATS = {".nii": pb.VOLUME_FORMAT_NIFTI, ".nii.gz": pb.VOLUME_FORMAT_NIFTI,
            ".nrrd": pb.VOLUME_FORMAT_NRRD, ".mha": pb.VOLUME_FORMAT_METAIMAGE}
_LABEL_TYPES = {pb.PIXEL_TYPE_UINT8: "<u1", pb.PIXEL_TYPE_UINT16: "<u2",
                pb.PIXEL_TYPE_INT32: "<i4"}


class DdmError(Exception):
    """A call the server refused or that failed: `code` (a grpc.StatusCode) and its message."""

    def __init__(self, code: grpc.StatusCode, message: str):
        super().__init__("%s: %s" % (code.name, message))
        self.code = code
        self.message = message


@dataclasses.dataclass(frozen=True)
class Seed:
    """A ball of `label` (0: a background seed, which trains the background's model)."""
    center: Tuple[float, float, float]  # LPS mm.
    radius: float                        # mm.
    label: int = 1


@dataclasses.dataclass(frozen=True)
class Frame:
    """A grid's geometry: voxel (i, j, k)'s centre is origin + direction @ (spacing * (i, j, k))."""
    size: Tuple[int, int, int]            # Voxels along i, j, k.
    spacing: Tuple[float, float, float]   # mm.
    origin: Tuple[float, float, float]    # LPS mm of voxel (0, 0, 0).
    direction: np.ndarray                 # 3 × 3; its columns are the i, j, k axes.

    def index_to_physical(self, ijk: Sequence[float]) -> np.ndarray:
        """The LPS point (mm) of a continuous index (i, j, k)."""
        return np.asarray(self.origin) + self.direction @ (np.asarray(self.spacing) *
                                                           np.asarray(ijk, dtype=float))


@dataclasses.dataclass(frozen=True)
class Volume:
    """An uploaded volume."""
    volume_id: str
    name: str
    frame: Frame
    already_stored: bool  # The server had these bytes (nothing new was stored).


@dataclasses.dataclass(frozen=True)
class Mesh:
    """The interface: triangles oriented towards their front label (labels[:, 0] < [:, 1])."""
    ids: np.ndarray        # (N,) uint64, stable vertex ids.
    points: np.ndarray     # (N, 3) float32, LPS mm.
    triangles: np.ndarray  # (M, 3) uint32 indices into points.
    labels: np.ndarray     # (M, 2) int32: (front, back).


@dataclasses.dataclass(frozen=True)
class LabelStats:
    label: int
    volume_mm3: float
    area_mm2: float
    components: Optional[int]            # When the snapshot measured the topology.
    euler_characteristic: Optional[int]


@dataclasses.dataclass(frozen=True)
class Result:
    """A session's result: its final (or latest) snapshot's mesh and measurements, and its
    labels on the volume's grid."""
    session_id: str
    state: str         # "finished", "cancelled", "failed", ...
    stop_reason: str   # "converged", "max_iterations", ...
    iterations: int
    labels: np.ndarray  # (k, j, i) int32; None when not fetched.
    frame: Frame
    mesh: Mesh
    stats: List[LabelStats]


def _frame(grid: pb.Grid) -> Frame:
    size = tuple(int(v) for v in grid.size)
    spacing = tuple(grid.spacing) if len(grid.spacing) == 3 else (1.0, 1.0, 1.0)
    origin = tuple(grid.origin) if len(grid.origin) == 3 else (0.0, 0.0, 0.0)
    direction = (np.array(grid.direction, dtype=float).reshape(3, 3)
                 if len(grid.direction) == 9 else np.eye(3))
    return Frame(size, spacing, origin, direction)


def _name(enum, value: int, prefix: str) -> str:
    return enum.Name(value)[len(prefix):].lower()


def _stats(snapshot: pb.Snapshot) -> List[LabelStats]:
    return [LabelStats(l.label, l.volume, l.area,
                       l.components if l.HasField("components") else None,
                       l.euler_characteristic if l.HasField("euler_characteristic") else None)
            for l in snapshot.labels]


def _mesh(m: pb.Mesh) -> Mesh:
    return Mesh(np.array(m.ids, dtype=np.uint64),
                np.array(m.positions, dtype=np.float32).reshape(-1, 3),
                np.array(m.triangles, dtype=np.uint32).reshape(-1, 3),
                np.array(m.triangle_labels, dtype=np.int32).reshape(-1, 2))


class Client:
    """A connection to ddm-server (or its gateway). Use as a context manager, or close()."""

    def __init__(self, server: str = "127.0.0.1:50051", token: Optional[str] = None,
                 tls: bool = False, root_certificates: Optional[bytes] = None,
                 timeout: float = 120.0, max_message_mib: int = 256):
        options = [("grpc.max_receive_message_length", max_message_mib << 20),
                   ("grpc.max_send_message_length", max_message_mib << 20)]
        if tls or root_certificates is not None:
            creds = grpc.ssl_channel_credentials(root_certificates=root_certificates)
            if token:
                creds = grpc.composite_channel_credentials(
                    creds, grpc.access_token_call_credentials(token))
            self._channel = grpc.secure_channel(server, creds, options=options)
            self._metadata = ()
        else:
            self._channel = grpc.insecure_channel(server, options=options)
            # On loopback without TLS the token travels as plain metadata (as `ddm` sends it).
            self._metadata = (("authorization", "Bearer " + token),) if token else ()
        self._stub = rpc.SegmentationServiceStub(self._channel)
        self._timeout = timeout

    def close(self) -> None:
        self._channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _call(self, method, request, timeout=None):
        try:
            return method(request, timeout=timeout or self._timeout, metadata=self._metadata)
        except grpc.RpcError as e:
            raise DdmError(e.code(), e.details()) from None

    # -- Volumes --------------------------------------------------------------------------

    def _upload(self, header: pb.UploadHeader, payload: bytes) -> Volume:
        header.total_bytes = len(payload)
        header.sha256 = hashlib.sha256(payload).digest()  # Stored bytes are answered at once.

        def messages():
            yield pb.UploadVolumeRequest(header=header)
            for at in range(0, len(payload), _CHUNK):
                yield pb.UploadVolumeRequest(chunk=payload[at:at + _CHUNK])

        try:
            v = self._stub.UploadVolume(messages(), timeout=self._timeout,
                                        metadata=self._metadata)
        except grpc.RpcError as e:
            raise DdmError(e.code(), e.details()) from None
        return Volume(v.volume_id, v.name, _frame(v.grid), v.already_stored)

    def upload_file(self, path: Union[str, os.PathLike]) -> Volume:
        """Uploads a .nii, .nii.gz, .nrrd or .mha file as it is (the server decodes it)."""
        path = os.fspath(path)
        fmt = next((f for ext, f in _FORMATS.items() if path.endswith(ext)), None)
        if fmt is None:
            raise ValueError("%s: upload .nii, .nii.gz, .nrrd or .mha files, or a numpy array "
                             "(upload_array)" % path)
        with open(path, "rb") as f:
            payload = f.read()
        return self._upload(pb.UploadHeader(format=fmt, name=os.path.basename(path)), payload)

    def upload_array(self, voxels: np.ndarray, spacing: Sequence[float] = (1, 1, 1),
                     origin: Sequence[float] = (0, 0, 0),
                     direction: Optional[np.ndarray] = None, name: str = "array") -> Volume:
        """Uploads a 3D array indexed [k, j, i] (float32 on the wire), on the grid given."""
        a = np.asarray(voxels)
        if a.ndim != 3:
            raise ValueError("upload_array: a 3D array [k, j, i] is needed (got %d dims)" % a.ndim)
        d = np.eye(3) if direction is None else np.asarray(direction, dtype=float)
        grid = pb.Grid(size=[a.shape[2], a.shape[1], a.shape[0]], spacing=list(spacing),
                       origin=list(origin), direction=list(d.reshape(9)))
        header = pb.UploadHeader(format=pb.VOLUME_FORMAT_RAW, pixel_type=pb.PIXEL_TYPE_FLOAT32,
                                 grid=grid, name=name)
        return self._upload(header, np.ascontiguousarray(a, dtype="<f4").tobytes())

    def delete_volume(self, volume_id: str) -> None:
        self._call(self._stub.DeleteVolume, pb.DeleteVolumeRequest(volume_id=volume_id))

    def volumes(self) -> List[Volume]:
        r = self._call(self._stub.ListVolumes, pb.ListVolumesRequest())
        return [Volume(v.volume_id, v.name, _frame(v.grid), False) for v in r.volumes]

    # -- Sessions -------------------------------------------------------------------------

    def create_session(self, volume: Union[Volume, str, os.PathLike, np.ndarray],
                       seeds: Iterable[Seed], parameters: Optional[dict] = None,
                       label_names: Optional[Dict[int, str]] = None, name: str = "",
                       **array_grid) -> str:
        """Creates a session (not started) and returns its id. `volume`: an uploaded Volume, a
        file path or a numpy array (uploaded first; `array_grid`: upload_array's spacing,
        origin, direction). `parameters`: SegmentationParameters as a dict of its JSON names,
        e.g. {"edge_length": 1.5, "convergence": {"max_iterations": 300}}."""
        if isinstance(volume, np.ndarray):
            volume = self.upload_array(volume, **array_grid)
        elif not isinstance(volume, Volume):
            volume = self.upload_file(volume)
        request = pb.CreateSessionRequest(volume_id=volume.volume_id, name=name)
        for s in seeds:
            request.seeds.add(center=pb.Vec3(x=s.center[0], y=s.center[1], z=s.center[2]),
                              radius=s.radius, label=s.label)
        if parameters:
            json_format.ParseDict(parameters, request.parameters)
        for label, text in sorted((label_names or {}).items()):
            request.label_descriptions.add(label=label, name=text)
        return self._call(self._stub.CreateSession, request).session_id

    def evolve(self, session_id: str, on_snapshot: Optional[Callable[[pb.Snapshot], None]] = None,
               every: int = 1, meshes: bool = False) -> pb.Snapshot:
        """Starts (or follows) the session's evolution; calls on_snapshot with each snapshot
        (measurements only unless `meshes`) and returns the final one."""
        options = pb.SnapshotOptions(every=every, stats_only=not meshes)
        last = None
        try:
            for snapshot in self._stub.Evolve(
                    pb.EvolveRequest(session_id=session_id, snapshots=options),
                    metadata=self._metadata):
                last = snapshot
                if on_snapshot is not None:
                    on_snapshot(snapshot)
        except grpc.RpcError as e:
            raise DdmError(e.code(), e.details()) from None
        if last is None or not last.final:
            raise DdmError(grpc.StatusCode.UNAVAILABLE, "the stream ended before the session did")
        return last

    def result(self, session_id: str, labels: bool = True, mesh: bool = True) -> Result:
        """The session's result (its latest snapshot if it still runs)."""
        request = pb.GetResultRequest(session_id=session_id, skip_mesh=not mesh,
                                      skip_labels=not labels)
        snapshot, header, chunks = None, None, []
        try:
            for part in self._stub.GetResult(request, timeout=self._timeout,
                                             metadata=self._metadata):
                which = part.WhichOneof("part")
                if which == "snapshot":
                    snapshot = part.snapshot
                elif which == "labels_header":
                    header = part.labels_header
                elif which == "labels_chunk":
                    chunks.append(part.labels_chunk)
        except grpc.RpcError as e:
            raise DdmError(e.code(), e.details()) from None
        if snapshot is None:
            raise DdmError(grpc.StatusCode.DATA_LOSS, "the result had no snapshot")
        array, frame = None, None
        if header is not None:
            payload = b"".join(chunks)
            if len(payload) != header.total_bytes or \
                    hashlib.sha256(payload).digest() != header.sha256:
                raise DdmError(grpc.StatusCode.DATA_LOSS, "the label image arrived damaged")
            if header.encoding != pb.LABEL_ENCODING_RAW or header.pixel_type not in _LABEL_TYPES:
                raise DdmError(grpc.StatusCode.UNIMPLEMENTED, "unexpected label image layout")
            frame = _frame(header.grid)
            array = np.frombuffer(payload, dtype=_LABEL_TYPES[header.pixel_type]).astype(
                np.int32).reshape(frame.size[2], frame.size[1], frame.size[0])
        return Result(session_id, _name(pb.SessionState, snapshot.state, "SESSION_STATE_"),
                      _name(pb.StopReason, snapshot.stop_reason, "STOP_REASON_"),
                      snapshot.iteration, array, frame, _mesh(snapshot.mesh), _stats(snapshot))

    def segment(self, volume: Union[Volume, str, os.PathLike, np.ndarray], seeds: Iterable[Seed],
                parameters: Optional[dict] = None, label_names: Optional[Dict[int, str]] = None,
                on_snapshot: Optional[Callable[[pb.Snapshot], None]] = None, name: str = "",
                **array_grid) -> Result:
        """Uploads (if needed), creates, evolves to the end and returns the Result."""
        session_id = self.create_session(volume, seeds, parameters, label_names, name,
                                         **array_grid)
        self.evolve(session_id, on_snapshot)
        return self.result(session_id)

    def sessions(self) -> List[pb.Session]:
        return list(self._call(self._stub.ListSessions, pb.ListSessionsRequest()).sessions)

    def cancel(self, session_id: str) -> pb.Session:
        return self._call(self._stub.CancelSession, pb.CancelSessionRequest(session_id=session_id))

    def delete_session(self, session_id: str) -> None:
        self._call(self._stub.DeleteSession, pb.DeleteSessionRequest(session_id=session_id))

    # Steering a session between two of its iterations (EditSession): each call is one revision,
    # all its edits or none; the answer's session says where it stands.

    def edit(self, session_id: str, edits: Iterable[pb.Edit],
             expected_revision: Optional[int] = None) -> pb.EditSessionResponse:
        """Applies ddm.v1.Edit messages in order (see the add_seed ... rewind helpers)."""
        request = pb.EditSessionRequest(session_id=session_id, edits=list(edits))
        if expected_revision is not None:
            request.expected_revision = expected_revision
        return self._call(self._stub.EditSession, request)

    def add_seed(self, session_id: str, seed: Seed) -> pb.EditSessionResponse:
        """Paints a seed ball of a material (label >= 1) over the running model, in place."""
        return self.edit(session_id, [pb.Edit(add_seed=pb.Seed(
            center=pb.Vec3(x=seed.center[0], y=seed.center[1], z=seed.center[2]),
            radius=seed.radius, label=seed.label))])

    def erase(self, session_id: str, center: Sequence[float], radius: float,
              to_label: Optional[int] = None) -> pb.EditSessionResponse:
        """Erases a ball: it becomes to_label, or the label that surrounds it."""
        erase = pb.Erase(center=pb.Vec3(x=center[0], y=center[1], z=center[2]), radius=radius)
        if to_label is not None:
            erase.to_label = to_label
        return self.edit(session_id, [pb.Edit(erase=erase)])

    def set_parameters(self, session_id: str, parameters: dict,
                       clear: Iterable[str] = ()) -> pb.EditSessionResponse:
        """Changes parameters (a dict in SegmentationParameters' JSON form, e.g.
        {"forces": {"regionWeight": 2}}) from the next iteration on; `clear` resets fields."""
        set_parameters = pb.SetParameters(clear=list(clear))
        json_format.ParseDict(parameters, set_parameters.parameters)
        return self.edit(session_id, [pb.Edit(set_parameters=set_parameters)])

    def pause(self, session_id: str) -> pb.EditSessionResponse:
        return self.edit(session_id, [pb.Edit(pause=pb.Pause())])

    def resume(self, session_id: str) -> pb.EditSessionResponse:
        return self.edit(session_id, [pb.Edit(resume=pb.Resume())])

    def step(self, session_id: str, iterations: int = 1) -> pb.EditSessionResponse:
        """Runs `iterations` iterations, then pauses."""
        return self.edit(session_id, [pb.Edit(step=pb.StepIterations(iterations=iterations))])

    def rewind(self, session_id: str, iteration: int) -> pb.EditSessionResponse:
        """Back to the exact model after `iteration` (one of the last 32: Session's
        rewind_from_iteration says from which)."""
        return self.edit(session_id, [pb.Edit(rewind=pb.Rewind(iteration=iteration))])
