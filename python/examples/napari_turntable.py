"""volshade in napari: an image layer rendered by a volshade.Renderer that
follows napari's 3-D camera. Not run in CI (it needs napari and a display).

    pip install napari[all] && python python/examples/napari_turntable.py [FILE]

The volume (a file, or a generated phantom) is shown as napari's own 3-D
layer; a second, 2-D viewer window shows volshade's shaded frame of the same
view, redrawn whenever the camera turns. The Renderer prepares the volume
once, so each redraw is one static-mode frame (milliseconds).
"""

import sys

import napari
import numpy as np

import volshade

source = sys.argv[1] if len(sys.argv) > 1 else "phantom:size=192"
if source.startswith("phantom") or source.startswith("sphere"):
    volume = volshade.Renderer(source, size=(512, 512), fit="every-view")
    data = None
else:
    scan = volshade.read(source)
    volume = volshade.Renderer(scan, size=(512, 512), fit="every-view")
    data = scan.array

viewer = napari.Viewer(ndisplay=3, title="napari")
if data is not None:
    viewer.add_image(data, name="volume", rendering="mip")
shaded = napari.Viewer(title="volshade")
layer = shaded.add_image(volume.render(), name="volshade", rgb=False)


def redraw(event=None):
    # napari's camera angles are (rx, ry, rz) in degrees about z, y, x of
    # the data's zyx axes; volshade turns about x, then y, then z.
    rz, ry, rx = viewer.camera.angles
    layer.data = volume.render(rotate=(rx, ry, rz))


viewer.camera.events.angles.connect(redraw)
redraw()
napari.run()
