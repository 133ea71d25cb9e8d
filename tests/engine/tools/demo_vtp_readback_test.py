"""Runs ddm_engine_demo and reads every .vtp of its .pvd series back with VTK's own XML reader.

Checks that each file parses, has the point and triangle counts the demo reported, carries the
vertex_id / front_label / back_label arrays, and is a closed surface (no boundary edges).
Usage: demo_vtp_readback_test.py DEMO_BINARY OUT_DIR
"""
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

import vtk


def main():
    demo, out = sys.argv[1], sys.argv[2]
    shutil.rmtree(out, ignore_errors=True)
    run = subprocess.run([demo, "--scene=merge", "--steps=8", "--every=2", "--out=" + out],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    reported = {m.group(1): (int(m.group(2)), int(m.group(3))) for m in re.finditer(
        r"wrote (\S+\.vtp): (\d+) points, (\d+) triangles", run.stdout)}
    assert len(reported) == 5, run.stdout  # Iterations 0, 2, 4, 6, 8.

    series = ET.parse(os.path.join(out, "evolution.pvd")).getroot()
    datasets = series.findall("./Collection/DataSet")
    assert [d.get("file") for d in datasets] == sorted(reported), datasets
    times = [float(d.get("timestep")) for d in datasets]
    assert times == sorted(times) and len(set(times)) == len(times), times

    for d in datasets:
        name = d.get("file")
        reader = vtk.vtkXMLPolyDataReader()
        reader.SetFileName(os.path.join(out, name))
        reader.Update()
        poly = reader.GetOutput()
        points, triangles = reported[name]
        assert poly.GetNumberOfPoints() == points, (name, poly.GetNumberOfPoints(), points)
        assert poly.GetNumberOfPolys() == triangles, (name, poly.GetNumberOfPolys(), triangles)
        assert points > 100 and triangles > 100, name
        ids = poly.GetPointData().GetArray("vertex_id")
        assert ids is not None and ids.GetNumberOfTuples() == points, name
        for array in ("front_label", "back_label"):
            labels = poly.GetCellData().GetArray(array)
            assert labels is not None and labels.GetNumberOfTuples() == triangles, (name, array)
        assert poly.GetCellData().GetArray("back_label").GetRange() == (1.0, 1.0), name
        edges = vtk.vtkFeatureEdges()
        edges.SetInputData(poly)
        edges.BoundaryEdgesOn()
        edges.FeatureEdgesOff()
        edges.ManifoldEdgesOff()
        edges.NonManifoldEdgesOff()
        edges.Update()
        assert edges.GetOutput().GetNumberOfLines() == 0, (name, "has boundary edges")
    print(f"{len(datasets)} passed, 0 failed")


if __name__ == "__main__":
    main()
