"""Prints the point and triangle counts of a .vtp file read with VTK's own XML reader, and
whether the expected point/cell arrays are there: "<points> <polys> <has_arrays>"."""
import sys

import vtk

reader = vtk.vtkXMLPolyDataReader()
reader.SetFileName(sys.argv[1])
reader.Update()
data = reader.GetOutput()
arrays = (data.GetPointData().GetArray("vertex_id") is not None and
          data.GetCellData().GetArray("front_label") is not None and
          data.GetCellData().GetArray("back_label") is not None)
print(data.GetNumberOfPoints(), data.GetNumberOfPolys(), int(arrays))
