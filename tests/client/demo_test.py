"""The README's main job (deploy/demo.sh) runs and leaves its outputs: a finished, converged
segmentation of the linked tori with Dice >= 0.98, two components of genus one, and a final.vtp
that VTK's reader opens with the summary's counts.

    demo_test.py DEMO_SCRIPT WORKDIR
"""
import json
import os
import shutil
import subprocess
import sys

import vtk


def main():
    demo, work = sys.argv[1:3]
    shutil.rmtree(work, ignore_errors=True)
    run = subprocess.run([demo, work], capture_output=True, text=True, timeout=600, check=False)
    sys.stdout.write(run.stdout[-2000:])
    sys.stderr.write(run.stderr[-4000:])
    if run.returncode != 0:
        print("demo.sh failed with status", run.returncode, file=sys.stderr)
        return 1
    with open(os.path.join(work, "summary.json"), encoding="utf-8") as f:
        summary = json.load(f)
    problems = []
    if summary["state"] != "finished" or summary["stop_reason"] != "converged":
        problems.append("not converged: %s/%s" % (summary["state"], summary["stop_reason"]))
    if summary["dice"]["1"] < 0.98:
        problems.append("Dice %.4f < 0.98" % summary["dice"]["1"])
    label = summary["labels"][0]
    if label["components"] != 2 or label["euler_characteristic"] != 0:
        problems.append("topology: %d components, chi %d" % (label["components"],
                                                             label["euler_characteristic"]))
    for name in ["evolution.pvd", "labels.nii.gz", "overlay_axial.png", "phantom.nii.gz",
                 "phantom_truth.nii.gz", "labels.ctbl", "labels_itksnap.txt", "scene.pvsm",
                 "labels.vti", "volume.vti", "montage.png"]:
        if not os.path.exists(os.path.join(work, name)):
            problems.append("missing " + name)
    reader = vtk.vtkXMLPolyDataReader()
    reader.SetFileName(os.path.join(work, "final.vtp"))
    reader.Update()
    mesh = reader.GetOutput()
    if (mesh.GetNumberOfPoints(), mesh.GetNumberOfPolys()) != (summary["vertices"],
                                                               summary["triangles"]):
        problems.append("final.vtp has %d points, %d triangles; the summary says %d, %d" % (
            mesh.GetNumberOfPoints(), mesh.GetNumberOfPolys(), summary["vertices"],
            summary["triangles"]))
    if "iteration" not in run.stderr:
        problems.append("no progress shown")
    for p in problems:
        print("demo:", p, file=sys.stderr)
    shutil.rmtree(work, ignore_errors=True)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
