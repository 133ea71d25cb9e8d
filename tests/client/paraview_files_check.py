"""Reads the ParaView files of a `ddm` output directory with VTK's own readers and prints what
they hold, one "key values..." line each: volume.vti's and labels.vti's dims, origin, spacing,
direction (exact reprs), voxel sums and SPACE; final.vtp's SPACE; and, for every FileName in
scene.pvsm, "state FILE exists|missing". Usage: paraview_files_check.py OUT_DIR"""
import os
import sys
import xml.etree.ElementTree as ET

import vtk
from vtk.util.numpy_support import vtk_to_numpy


def space_of(data):
    s = data.GetFieldData().GetAbstractArray("SPACE")
    return s.GetValue(0) if s is not None else "none"


def main():
    out = sys.argv[1]
    for name in ("volume", "labels"):
        reader = vtk.vtkXMLImageDataReader()
        reader.SetFileName(os.path.join(out, name + ".vti"))
        reader.Update()
        image = reader.GetOutput()
        print(name, "dims", *image.GetDimensions())
        print(name, "origin", *(repr(x) for x in image.GetOrigin()))
        print(name, "spacing", *(repr(x) for x in image.GetSpacing()))
        m = image.GetDirectionMatrix()
        print(name, "direction", *(repr(m.GetElement(r, c)) for r in range(3) for c in range(3)))
        values = vtk_to_numpy(image.GetPointData().GetScalars())
        print(name, "sum", repr(float(values.astype("float64").sum())))
        print(name, "space", space_of(image))
    reader = vtk.vtkXMLPolyDataReader()
    reader.SetFileName(os.path.join(out, "final.vtp"))
    reader.Update()
    print("final space", space_of(reader.GetOutput()))
    state = ET.parse(os.path.join(out, "scene.pvsm")).getroot()
    for prop in state.iter("Property"):
        if prop.get("name") == "FileName":
            for element in prop.iter("Element"):
                path = element.get("value")
                print("state", os.path.relpath(path, out),
                      "exists" if os.path.isabs(path) and os.path.exists(path) else "missing")


if __name__ == "__main__":
    main()
