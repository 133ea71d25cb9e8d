"""Reads a .vtp with VTK's own XML reader and prints what it holds, one item per line, exactly
(repr of every double): "space S", "points N", then "p x y z" per point, "t a b c front back" per
triangle and "id N" per point id. Usage: vtp_dump.py FILE.vtp"""
import sys

import vtk

reader = vtk.vtkXMLPolyDataReader()
reader.SetFileName(sys.argv[1])
reader.Update()
poly = reader.GetOutput()
space = poly.GetFieldData().GetAbstractArray("SPACE")
print("space", space.GetValue(0) if space is not None else "none")
print("points", poly.GetNumberOfPoints())
for i in range(poly.GetNumberOfPoints()):
    print("p", *(repr(x) for x in poly.GetPoint(i)))
ids = poly.GetPointData().GetArray("vertex_id")
front = poly.GetCellData().GetArray("front_label")
back = poly.GetCellData().GetArray("back_label")
polys = poly.GetPolys()
polys.InitTraversal()
cell = vtk.vtkIdList()
t = 0
while polys.GetNextCell(cell):
    print("t", *(cell.GetId(k) for k in range(cell.GetNumberOfIds())), int(front.GetTuple1(t)),
          int(back.GetTuple1(t)))
    t += 1
for i in range(ids.GetNumberOfTuples()):
    print("id", int(ids.GetTuple1(i)))
