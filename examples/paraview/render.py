"""Open a results file's XDMF sidecar in ParaView, check what it reads, and save a picture.

    pvbatch examples/paraview/render.py RESULTS.xmf PICTURE.png [FIELD]

It does in a script what docs/results.md describes in the ParaView window: the XDMF reader, the
last frame, the particles as points coloured by FIELD (default: the velocity's magnitude). It
prints, as JSON, each point array's number of components and its range over the last frame, so
a test can compare them with the HDF5 file.
"""
import json
import sys

from paraview import simple

xmf, png = sys.argv[1], sys.argv[2]
field = sys.argv[3] if len(sys.argv) > 3 else "velocity"

reader = simple.XDMFReader(FileNames=[xmf])
times = list(reader.TimestepValues) if reader.TimestepValues else [0.0]
reader.UpdatePipeline(times[-1])
arrays = {}
for name in reader.PointData.keys():
    array = reader.PointData[name]
    arrays[name] = {"components": array.GetNumberOfComponents(),
                    "ranges": [list(array.GetRange(k)) for k in range(array.GetNumberOfComponents())]}
print("ARRAYS " + json.dumps({"times": times, "arrays": arrays}))

view = simple.GetActiveViewOrCreate("RenderView")
view.ViewSize = [900, 500]
view.ViewTime = times[-1]
display = simple.Show(reader, view)
display.SetRepresentationType("Points")
display.PointSize = 4.0
simple.ColorBy(display, ("POINTS", field, "Magnitude"))
display.RescaleTransferFunctionToDataRange(True, False)
display.SetScalarBarVisibility(view, True)
view.InteractionMode = "2D"
view.ResetCamera()
simple.GetActiveCamera().Zoom(1.3)           # the scene fills the picture
simple.SaveScreenshot(png, view, ImageResolution=[900, 500])
