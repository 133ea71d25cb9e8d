"""ddm_client: a typed Python API over ddm-server's gRPC service.

    import numpy as np
    from ddm_client import Client, Seed

    with Client("127.0.0.1:50051") as ddm:
        result = ddm.segment("head.nii.gz", [Seed((0, 8, 18), 15, label=1)],
                             on_snapshot=lambda s: print(s.iteration, s.num_vertices))
    result.labels        # numpy int32 array, shape (k, j, i) on the volume's grid
    result.frame         # its origin, spacing and direction (LPS mm)
    result.mesh.points   # (N, 3) float32, LPS mm; result.mesh.triangles (M, 3); .labels (M, 2)

Coordinates are LPS millimetres (ITK's and DICOM's patient space; 3D Slicer shows RAS: negate x
and y). Volumes are numpy arrays indexed [k, j, i] (i fastest, as NIfTI and ITK store them) or
files the server decodes (.nii, .nii.gz, .nrrd, .mha). Errors are DdmError with the gRPC code
and the server's message (which names the field it refused).
"""
from ddm_client.client import (Client, DdmError, Frame, LabelStats, Mesh, Result, Seed,
                               Volume)

__all__ = ["Client", "DdmError", "Frame", "LabelStats", "Mesh", "Result", "Seed", "Volume"]
