"""The slow, obvious paths that the face pipeline's quick ones are tested against."""

import numpy as np

from shapemetric.face.warp import remap, still_pixels


def apply_map_obvious(pixels, warp, resampling):
    """`apply_map` the obvious way: resample the whole window, then put back every pixel the
    map leaves where it is (a boolean index)."""
    out = np.array(pixels, copy=True)
    region = remap(pixels, warp.map_x, warp.map_y, resampling)
    still = still_pixels(warp)
    region[still] = pixels[warp.window][still]
    out[warp.window] = region
    return out
