"""Writing small probes for tests: one helper for the core, add-on and comparison tests."""

import numpy as np
import OpenEXR


def write_exr(path, rgb, compression=OpenEXR.ZIP_COMPRESSION):
    """Write an H x W x 3 array (row 0 at the top) as a float32 scanline OpenEXR file; its path.
    Uncompressed, every image of one size gives a file of one size."""
    header = {"compression": compression, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {"RGB": np.ascontiguousarray(rgb, np.float32)}) as exr:
        exr.write(str(path))
    return str(path)
