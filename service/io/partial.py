"""Partial panoramas: a photo sphere that covers part of the sphere, placed by its GPano
cropped-area fields into its full equirectangular canvas.

The canvas is ``FullPanoWidthPixels`` x ``FullPanoHeightPixels`` (2:1, one pixel of slack);
the image sits at column ``CroppedAreaLeftPixels`` (wrapping around the sphere) and row
``CroppedAreaTopPixels``. Outside it nothing is known: the canvas is 0 there and the
``valid`` mask says so. An image resized since it was written (its size a uniform scaling of
the cropped size) has the fields scaled with it; any other disagreement is 422
``invalid_cropped_area``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from service.errors import InputError
from service.io.xmp import PhotoSphere

SCALE_TOLERANCE = 0.01  # the largest relative difference of the two sides' scale factors


@dataclass(frozen=True)
class CroppedArea:
    """Where an image lies in its full panorama, pixels: the full canvas's size, the
    image's size and its left and top offsets."""

    full_width: int
    full_height: int
    width: int
    height: int
    left: int
    top: int

    @property
    def partial(self) -> bool:
        return self.width < self.full_width or self.height < self.full_height


def _invalid(message: str) -> InputError:
    return InputError("invalid_cropped_area", f"inconsistent GPano cropped area: {message}")


def cropped_area(sphere: PhotoSphere | None, shown_size: tuple[int, int]) -> CroppedArea | None:
    """The cropped area of an image of ``shown_size`` (width, height) that ``sphere``
    declares, scaled to the image's size; None where the file declares no full panorama or
    the image is all of it. ``InputError`` ``invalid_cropped_area`` for fields that
    contradict each other or the image."""
    if sphere is None or sphere.full_width is None or sphere.full_height is None:
        return None
    width, height = shown_size
    full_w, full_h = sphere.full_width, sphere.full_height
    crop_w = sphere.cropped_width if sphere.cropped_width is not None else width
    crop_h = sphere.cropped_height if sphere.cropped_height is not None else height
    left, top = sphere.cropped_left or 0, sphere.cropped_top or 0
    if min(full_w, full_h, crop_w, crop_h) <= 0:
        raise _invalid("a size is zero")
    if abs(full_w - 2 * full_h) > 1:
        raise _invalid(f"the full panorama {full_w}x{full_h} is not 2:1")
    if crop_w > full_w or crop_h > full_h or top + crop_h > full_h or left >= full_w:
        raise _invalid(
            f"a {crop_w}x{crop_h} area at left {left}, top {top} does not fit in the "
            f"{full_w}x{full_h} panorama"
        )
    if (width, height) != (crop_w, crop_h):
        sx, sy = width / crop_w, height / crop_h
        if abs(sx - sy) > SCALE_TOLERANCE * max(sx, sy):
            raise _invalid(f"the image is {width}x{height}, the cropped area {crop_w}x{crop_h}")
        full_h = round(full_h * sx)
        left, top = round(left * sx), min(round(top * sx), full_h - height)
    # the canvas is exactly 2:1 (a one-pixel difference moves the columns by under a pixel)
    area = CroppedArea(2 * full_h, full_h, width, height, left % (2 * full_h), top)
    return area if area.partial else None


def place(image: np.ndarray, area: CroppedArea) -> tuple[np.ndarray, np.ndarray]:
    """``image`` in its full canvas (0 outside) and the canvas's ``valid`` mask (bool)."""
    canvas = np.zeros((area.full_height, area.full_width, *image.shape[2:]), image.dtype)
    valid = np.zeros((area.full_height, area.full_width), bool)
    columns = (area.left + np.arange(area.width)) % area.full_width
    rows = slice(area.top, area.top + area.height)
    canvas[rows, columns] = image
    valid[rows, columns] = True
    return canvas, valid
