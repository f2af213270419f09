"""Pixel formats: any decoded image to RGB uint8, and resizing (area when shrinking).

Channel order is RGB(A) everywhere in this project; 16-bit values scale by 255/65535 and float
values are taken as 0..1.
"""

from __future__ import annotations

import cv2
import numpy as np


def to_8bit(image: np.ndarray) -> np.ndarray:
    """The image as uint8, channels kept: 16-bit values scaled by 255/65535, float values
    taken as 0..1 (clipped); uint8 images are returned as they are."""
    if image.dtype == np.uint8:
        return image
    if image.dtype == np.uint16:
        return np.rint(image.astype(np.float32) * np.float32(255.0 / 65535.0)).astype(np.uint8)
    if image.dtype == np.float32:
        return np.rint(np.clip(image, 0.0, 1.0) * 255.0).astype(np.uint8)
    raise ValueError(f"image dtype must be uint8, uint16 or float32. Got {image.dtype}.")


def to_16bit(image: np.ndarray) -> np.ndarray:
    """The image as uint16, channels kept: 8-bit values scaled by 65535/255, float values
    taken as 0..1 (clipped); uint16 images are returned as they are."""
    if image.dtype == np.uint16:
        return image
    if image.dtype == np.uint8:
        return image.astype(np.uint16) * np.uint16(257)
    if image.dtype == np.float32:
        return np.rint(np.clip(image, 0.0, 1.0) * 65535.0).astype(np.uint16)
    raise ValueError(f"image dtype must be uint8, uint16 or float32. Got {image.dtype}.")


def to_rgb8(image: np.ndarray) -> np.ndarray:
    """RGB uint8 (H, W, 3) from grey, RGB or RGBA images of dtype uint8, uint16 or float32.

    Alpha is dropped; the bit depth as in ``to_8bit``.
    """
    if image.ndim == 2:
        image = image[:, :, None]
    if image.ndim != 3 or image.shape[2] not in (1, 2, 3, 4):
        raise ValueError(f"expected a grey, RGB or RGBA image. Got shape {image.shape}.")
    channels = image.shape[2]
    out = to_8bit(image[:, :, :3] if channels >= 3 else image[:, :, :1])
    if out.shape[2] == 1:
        out = np.repeat(out, 3, axis=2)
    return np.ascontiguousarray(out)


def resize_image(image: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    """Resize to (height, width): area interpolation when shrinking, bilinear when enlarging."""
    height, width = hw
    if image.shape[:2] == (height, width):
        return image
    shrinking = image.shape[0] >= height and image.shape[1] >= width
    flag = cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR
    return cv2.resize(image, (width, height), interpolation=flag)
