"""A notebook-style tour of volshade from Python: run it as a script, or
paste its cells into Jupyter (each `# %%` is a cell).

    python python/examples/turntable.py [OUT.npz]

It needs only numpy; with Pillow installed it also writes
docs/python-turntable.png (a strip of turntable frames).
"""

# %% A volume from numpy: a blurred ball with a tunnel, in z-y-x order.
import sys
import time

import numpy as np

import volshade

z, y, x = np.mgrid[:96, :96, :96].astype(np.float32)
r = np.sqrt((x - 47.5) ** 2 + (y - 47.5) ** 2 + (z - 47.5) ** 2)
volume = np.clip(36 - r, 0, 1) * 1000  # float32 "Hounsfield-like" values
volume[np.hypot(x - 47.5, y - 60) < 8] = 0  # a tunnel along z
volume = volume.astype(np.float32)

# %% One frame: keywords are `volshade render`'s flags.
image = volshade.render(volume, spacing=(1.0, 0.8, 0.8), rotate=(20, 30, 0), size=(256, 256))
print("render:", image.shape, image.dtype)

# %% A turntable: prepared once (static mode), then each view is fast.
turntable = volshade.Renderer(volume, spacing=(1.0, 0.8, 0.8), size=(256, 256), fit="every-view")
start = time.perf_counter()
frames = [turntable.render(rotate=(20, a, 0)) for a in range(0, 360, 30)]
print(f"turntable: {len(frames)} frames, {1e3 * (time.perf_counter() - start) / len(frames):.1f} ms a frame ({turntable.prepared})")

# %% A colour map: (H, W, 3); here a maximum intensity projection of the built-in vessel phantom.
glass = volshade.render("vessels:size=128", blend="mip", colour="hot", rotate=(20, 30, 0), size=(256, 256))
print("composite:", glass.shape)

# %% Gradients as an array: (z, y, x, 3) int16, components (G_z, G_y, G_x).
g = volshade.gradient(volume, estimator="farid5")
print("gradient:", g.shape, g.dtype, "largest |G|:", np.abs(g).max())

# %% Save.
out = sys.argv[1] if len(sys.argv) > 1 else None
if out:
    np.savez_compressed(out, image=image, frames=np.stack(frames), glass=glass)
try:
    from PIL import Image

    strip = np.concatenate([np.stack([f] * 3, -1) for f in frames[:4]] + [glass], axis=1)
    Image.fromarray(strip).save("docs/python-turntable.png", optimize=True)
    print("wrote docs/python-turntable.png")
except ImportError:
    pass
