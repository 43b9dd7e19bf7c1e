"""VTK's CPU ray caster (vtkFixedPointVolumeRayCastMapper) on an 8-bit raw
volume: the peer of `volshade bench` in bench/peers/vtk.sh.

    python vtk_peer.py RAW NX,NY,NZ SX,SY,SZ WxH FRAMES THREADS MODE [PNG]

MODE is `surface:T` (an iso-surface as a ray caster draws one: opacity 0
below grey T, 1 from T, shaded) or `ramp:LO:HI:A` (opacity 0 up to LO, linear
to A at HI, held; shaded), grey colour. Frame k is seen from volshade
bench's view k (degrees about x, y, z: 17 + 7k, 29 + 11k, 3k), parallel
projection, the volume fitted to the image. Prints one JSON line: the
median ms per frame and each frame's. Needs a display (Xvfb) or an
offscreen OpenGL; nothing of VTK is part of volshade.
"""

import json
import statistics
import sys
import time

import numpy as np
import vtk
from vtk.util import numpy_support


def main() -> None:
    raw, dims, spacing, size, frames, threads, mode = sys.argv[1:8]
    nx, ny, nz = (int(v) for v in dims.split(","))
    sx, sy, sz = (float(v) for v in spacing.split(","))
    w, h = (int(v) for v in size.split("x"))
    frames, threads = int(frames), int(threads)

    data = np.fromfile(raw, dtype=np.uint8)
    if data.size != nx * ny * nz:
        sys.exit(f"{raw}: {data.size} bytes, not {nx}x{ny}x{nz}")
    image = vtk.vtkImageData()
    image.SetDimensions(nx, ny, nz)
    image.SetSpacing(sx, sy, sz)
    array = numpy_support.numpy_to_vtk(data, deep=True, array_type=vtk.VTK_UNSIGNED_CHAR)
    image.GetPointData().SetScalars(array)

    opacity = vtk.vtkPiecewiseFunction()
    kind, *args = mode.split(":")
    if kind == "surface":
        t = float(args[0])
        opacity.AddPoint(0, 0.0)
        opacity.AddPoint(t - 0.5, 0.0)
        opacity.AddPoint(t, 1.0)
        opacity.AddPoint(255, 1.0)
    elif kind == "ramp":
        lo, hi, a = float(args[0]), float(args[1]), float(args[2])
        opacity.AddPoint(0, 0.0)
        opacity.AddPoint(lo, 0.0)
        opacity.AddPoint(hi, a)
        opacity.AddPoint(255, a)
    else:
        sys.exit(f"MODE {mode}: surface:T or ramp:LO:HI:A")
    colour = vtk.vtkColorTransferFunction()
    colour.AddRGBPoint(0, 0.0, 0.0, 0.0)
    colour.AddRGBPoint(255, 1.0, 1.0, 1.0)
    prop = vtk.vtkVolumeProperty()
    prop.SetScalarOpacity(opacity)
    prop.SetColor(colour)
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOn()
    prop.SetAmbient(0.1)
    prop.SetDiffuse(0.75)
    prop.SetSpecular(0.25)
    prop.SetSpecularPower(24)

    vtk.vtkMultiThreader.SetGlobalMaximumNumberOfThreads(threads)
    mapper = vtk.vtkFixedPointVolumeRayCastMapper()
    mapper.SetInputData(image)
    mapper.SetNumberOfThreads(threads)
    # Every frame at full quality: no interactive coarsening.
    mapper.AutoAdjustSampleDistancesOff()
    mapper.SetImageSampleDistance(1.0)
    mapper.SetSampleDistance(min(sx, sy, sz))
    volume = vtk.vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(prop)
    centre = [(nx - 1) * sx / 2, (ny - 1) * sy / 2, (nz - 1) * sz / 2]
    volume.SetOrigin(*centre)

    renderer = vtk.vtkRenderer()
    renderer.AddVolume(volume)
    renderer.SetBackground(0, 0, 0)
    window = vtk.vtkRenderWindow()
    window.SetOffScreenRendering(1)
    window.SetSize(w, h)
    window.AddRenderer(renderer)
    camera = renderer.GetActiveCamera()
    camera.ParallelProjectionOn()
    camera.SetFocalPoint(*centre)
    camera.SetPosition(centre[0], centre[1], centre[2] - 4 * max(nx * sx, ny * sy, nz * sz))
    camera.SetViewUp(0, -1, 0)
    radius = 0.5 * float(np.linalg.norm([nx * sx, ny * sy, nz * sz]))
    camera.SetParallelScale(radius)
    # The whole volume within the clipping range at every orientation.
    distance = 4 * max(nx * sx, ny * sy, nz * sz)
    camera.SetClippingRange(distance - 2 * radius, distance + 2 * radius)

    # One frame first: the mapper's set-up (gradients, tables) is not a frame.
    window.Render()
    times = []
    for k in range(frames):
        volume.SetOrientation(0, 0, 0)
        volume.RotateX(17 + 7 * k)
        volume.RotateY(29 + 11 * k)
        volume.RotateZ(3 * k)
        started = time.perf_counter()
        window.Render()
        times.append(1000 * (time.perf_counter() - started))
    if len(sys.argv) > 8:
        # The last frame as a PNG, to see what was timed.
        grab = vtk.vtkWindowToImageFilter()
        grab.SetInput(window)
        grab.ReadFrontBufferOff()
        writer = vtk.vtkPNGWriter()
        writer.SetFileName(sys.argv[8])
        writer.SetInputConnection(grab.GetOutputPort())
        writer.Write()
    print(json.dumps({"ms_per_frame": statistics.median(times), "frames_ms": times,
                      "vtk": vtk.vtkVersion.GetVTKVersion(), "threads": threads}))


if __name__ == "__main__":
    main()
