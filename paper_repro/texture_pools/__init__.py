"""Texture pools: the disjoint sets of images that texture training, validation and test rooms.

A synthetic sequence's room is textured from the pool of its role (``role`` of its ``[[synth.sequences]]``
entry; generated motions are training sequences; ``paper-repro synth --trajectory ... --out ...`` uses the test
pool unless ``--texture-pool`` names another). ``[synth.texture_pools]`` lists each pool's image ids:

- ``skimage:NAME``: a photograph or texture that scikit-image ships inside its wheel (``skimage/data``; nothing
  is downloaded), one of :data:`SKIMAGE_IMAGES`. Grayscale ones are colourised with a fixed two-colour ramp;
- ``tum:PATTERN``: TUM colour frames under ``synth.textures`` matching the glob ``PATTERN`` (for example
  ``fr1_desk_first9/rgb/*.png``), an explicit opt-in; ``paper-repro check`` refuses any frame of a test sequence;
- ``file:PATH``: any 8-bit image file (relative to the working folder).

The rest of each room's faces is procedural (``synth.scene.photo_fraction``), drawn from the room's seed.

:func:`check_pool_ids` (at config load) refuses malformed and unknown ids, an id listed twice and an id or a
scene (a stereo pair) in two pools; :func:`check_texture_pools` (``paper-repro check``) also decodes every image
and refuses two pools sharing pixels (sha256 of the decoded image) and any image that is a frame of a test
sequence (by its TUM stamp, or by its pixels against the test sequences' frames found on disk). Light: numpy and
Pillow only, so that ``check --committed`` loads no OpenCV.

The ids are :mod:`.ids`, the images :mod:`.images`, the check :mod:`.check`; the names are re-exported here.
"""

from paper_repro.texture_pools.check import PAPER_TEST_RECORDINGS, check_texture_pools, frame_stamp, recordings_of_tests
from paper_repro.texture_pools.ids import (
    POOL_RECIPE_VERSION,
    POOL_ROLES,
    RGB,
    SKIMAGE_IMAGES,
    SOURCES,
    SkimageImage,
    check_pool_ids,
    config_location,
    parse_image_id,
    pool_ids,
)
from paper_repro.texture_pools.images import (
    PoolImage,
    TexturePhotos,
    TexturePoolError,
    colourise,
    decode_rgb,
    load_texture_pool,
    load_texture_pools,
    pixel_overlaps,
    pixels_sha256,
    resolve_image_id,
    resolve_pool_images,
    skimage_data_dir,
)

__all__ = [
    "PAPER_TEST_RECORDINGS",
    "POOL_RECIPE_VERSION",
    "POOL_ROLES",
    "RGB",
    "SKIMAGE_IMAGES",
    "SOURCES",
    "PoolImage",
    "SkimageImage",
    "TexturePhotos",
    "TexturePoolError",
    "check_pool_ids",
    "check_texture_pools",
    "colourise",
    "config_location",
    "decode_rgb",
    "frame_stamp",
    "load_texture_pool",
    "load_texture_pools",
    "parse_image_id",
    "pixel_overlaps",
    "pixels_sha256",
    "pool_ids",
    "recordings_of_tests",
    "resolve_image_id",
    "resolve_pool_images",
    "skimage_data_dir",
]
