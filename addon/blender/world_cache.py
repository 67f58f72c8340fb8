"""The last world Create Lights read, kept for its next run while the world is unchanged.

An artist who tries 16, 32, then 64 lights, another method, shadow rule or horizon split changes
nothing the image gives: its validated radiance (ProbePixels, with the file's sha256), the world map,
its energy map and the probe's irradiance (core.pipeline.DerivedWorld). One world is kept, the last
one read; any other world, or any change of this one, drops it before the new one is read.

The key is every image's name and pointer, source, colour space, alpha mode and half-float setting,
and its pixels' origin: the file's device, inode, size, modification and status-change times (a
file replaced by another of the same size, its modification time set back, still has another inode
or status-change time), the packed file's sha256, or a generated image's settings; and every
Environment Texture's colour nodes (core.color_nodes.grading_key), lookup matrix, strength and
interpolation, and the uniform colour. Nothing is kept or reused for an image with unsaved edits
(``is_dirty``). Pixels Blender held before the read (a world shown in a viewport) may be older than
the file, and a later reload could not be told apart: they are kept only where the file, decoded
once more, gives the same (a linear EXR or .hdr, not packed). Nothing is kept, and the kept world
is dropped, when free memory is less than it takes.
"""

import hashlib
from dataclasses import dataclass

import bpy
import numpy as np

from ..core.color_nodes import grading_key
from ..core.pipeline import DerivedWorld, derive_world
from ..core.probe import ProbeError, free_memory_bytes, prepare_radiance
from ..core.probe_file import read_probe_pixels
from ..core.world_mix import MapSource
from .world_probe import SCENE_LINEAR_SPACES, image_origin, image_settings, read_world_image


@dataclass
class _KeptWorld:
    key: tuple
    pixels: dict  # image name -> world_probe.ProbePixels
    derived: DerivedWorld

    @property
    def nbytes(self):
        """The derived world's arrays, and each image's radiance where the world map is another array."""
        world_radiance = self.derived.world_map.radiance
        return self.derived.nbytes + sum(found.radiance.nbytes for found in self.pixels.values()
                                         if found.radiance is not world_radiance)


_kept = None


def world_pixels(probe, lighting_radiance):
    """({image: ProbePixels}, DerivedWorld) of the WorldProbe ``probe``: the kept ones while its world is
    unchanged, else read afresh (each image once, however often it is used) and kept where they can be.
    ``lighting_radiance(hdri, pixels)`` is the radiance an HDRI lights with (through its colour nodes)."""
    global _kept
    key = _world_key(probe)
    if _kept is not None and (key is None or key != _kept.key or not _memory_holds(_kept.nbytes)):
        _kept = None  # the last world's arrays go before this one's are read
    if _kept is not None:
        return {hdri.image: _kept.pixels[hdri.image.name] for hdri in probe.hdris}, _kept.derived
    held = [image for image in _images(probe) if image.source == "FILE" and image.has_data]
    pixels = {hdri.image: None for hdri in probe.hdris}
    for image in pixels:
        pixels[image] = read_world_image(image)
    keep = key is not None and all(_holds_the_file(image, pixels[image]) for image in held)
    sources = [MapSource(lighting_radiance(hdri, pixels[hdri.image]), hdri.strength, hdri.lookup_matrix,
                         hdri.texture.interpolation) for hdri in probe.hdris]
    derived = derive_world(sources, probe.constant_rgb, keep=keep)
    if keep and _world_key(probe) == key:  # unchanged while it was read
        kept = _KeptWorld(key, {image.name: found for image, found in pixels.items()}, derived)
        if _memory_holds(kept.nbytes):
            _kept = kept
    return pixels, derived


def kept_megabytes():
    """What the kept world holds, MB (0 when none is kept)."""
    return 0.0 if _kept is None else _kept.nbytes / 2**20


def release_kept_world():
    """Forget the kept world (a new file was loaded, the add-on unregistered, or memory is wanted)."""
    global _kept
    _kept = None


@bpy.app.handlers.persistent
def release_on_load(*_):
    """load_post handler: another file's images are others."""
    release_kept_world()


def _holds_the_file(image, found):
    """Whether the pixels Blender held for ``image`` (``found``, as read from them) are its file's now:
    decoded from the file on disk (EXR through OpenEXR, .hdr by the core, both Blender's values exactly
    in a linear space) they are the same. Then a reload brings the same pixels, and they can be kept."""
    colorspace = image.colorspace_settings
    if image.packed_file is not None or not (colorspace.is_data or colorspace.name in SCENE_LINEAR_SPACES):
        return False
    try:
        from_file = prepare_radiance(read_probe_pixels(found.source_path), name=found.source_path)
    except (ProbeError, MemoryError):
        return False
    return from_file.shape == found.radiance.shape and np.array_equal(from_file, found.radiance)


def _memory_holds(nbytes):
    free = free_memory_bytes()
    return free is None or free >= nbytes


def _images(probe):
    return list({hdri.image: None for hdri in probe.hdris})


def _world_key(probe):
    """Everything the kept world depends on, or None where an image cannot be kept (see the module)."""
    images = [_image_key(image) for image in _images(probe)]
    if any(image is None for image in images):
        return None
    uses = tuple((hdri.image.name, grading_key(hdri.grading), hdri.lookup_matrix.tobytes(), repr(hdri.strength),
                  hdri.texture.interpolation) for hdri in probe.hdris)
    return tuple(images), uses, repr(probe.constant_rgb)


def _image_key(image):
    if image.is_dirty:
        return None
    common = (image.name, image.as_pointer()) + image_settings(image)
    if image.packed_file is not None:
        return common + ("packed", hashlib.sha256(bytes(image.packed_file.data)).hexdigest())
    origin = image_origin(image)
    return None if origin is None or origin[0] == "missing" else common + origin
