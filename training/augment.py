"""Training augmentations for the upright models (paper, section III-A).

Exact and free: a random column shift (a yaw rotation) and a left-right mirror, with the label
moved by the same transform (``sphere.column_shift_rotation``, ``sphere.MIRROR``).
Photometric: box blur 3/5/7 with p = 0.3, Gaussian noise of variance 10-50 (0-255 scale) with
p = 0.4, and colour jitter (brightness, contrast, saturation, gamma).
"""

from __future__ import annotations

import cv2
import numpy as np

from service.geometry import sphere


def shift_and_mirror(
    image: np.ndarray, v: np.ndarray, rng: np.random.Generator, steps: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Random yaw by whole columns (by a multiple of W / ``steps`` when ``steps`` > 0, e.g. 4:
    quarter turns, which keep an axis an axis) and a mirror with p = 0.5; the up vector
    follows."""
    width = image.shape[1]
    shift = int(rng.integers(width)) if steps <= 0 else int(rng.integers(steps)) * width // steps
    image = np.roll(image, shift, axis=1)
    v = sphere.column_shift_rotation(shift, width) @ v
    if rng.random() < 0.5:
        image = image[:, ::-1]
        v = sphere.MIRROR @ v
    return np.ascontiguousarray(image), v


def photometric(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Blur (p 0.3), noise (p 0.4) and colour jitter on an RGB uint8 image."""
    x = image.astype(np.float32)
    if rng.random() < 0.3:
        k = int(rng.choice([3, 5, 7]))
        x = cv2.blur(x, (k, k))
    brightness = rng.uniform(0.75, 1.25)
    contrast = rng.uniform(0.75, 1.25)
    saturation = rng.uniform(0.7, 1.3)
    grey = x.mean(axis=2, keepdims=True)
    x = grey + (x - grey) * saturation
    x = (x - x.mean()) * contrast + x.mean()
    x *= brightness
    gamma = rng.uniform(0.8, 1.25)
    x = 255.0 * (np.clip(x, 0, 255) / 255.0) ** gamma
    if rng.random() < 0.4:
        x += rng.normal(0.0, np.sqrt(rng.uniform(10.0, 50.0)), x.shape).astype(np.float32)
    return np.clip(x + 0.5, 0, 255).astype(np.uint8)


def augment_batch(
    images: np.ndarray, vectors: np.ndarray, rng: np.random.Generator, steps: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Apply ``shift_and_mirror`` (``steps`` as there) and ``photometric`` to every sample."""
    out_images, out_vectors = [], []
    for image, v in zip(images, vectors, strict=True):
        image, v = shift_and_mirror(image, v, rng, steps)
        out_images.append(photometric(image, rng))
        out_vectors.append(v)
    return np.stack(out_images), np.stack(out_vectors)
