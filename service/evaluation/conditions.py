"""Capture conditions: seeded transformations of an upright panorama, as real captures differ.

``captured(upright, v, name, rng)`` is the panorama a camera with up vector ``v`` delivers under
the condition ``name``. *Scene* conditions change the upright panorama before the tilt, around
its world poles (what levelled virtual-tour panoramas carry):

- ``nadir-black``/``-grey``/``-blur``, ``zenith-...``, ``both-...``: a cap of radius 10-40
  degrees (both: the same radius) filled black, grey (a random level 80-180), or smeared (the
  cap replaced by a strong blur of itself and its rim), as stitching leaves the poles unfilled;
- ``band``: black above and below a smaller vertical field of view (each side 10-40 degrees);
- ``tripod``: a dark, irregular blob (6-15 degrees) near the nadir, with three thin legs;
- ``logo``: a disc of 8-20 degrees at the nadir, a flat colour with a ring and a word or two
  written across it (a virtual tour's nadir logo);
- ``shadow``: the photographer's shadow on the floor, a soft dark ellipse from near the nadir
  out to 35-65 degrees from it;
- ``glossy``: a dark glossy floor that mirrors the ceiling (the lower hemisphere darkened to
  0.15-0.5 and the upper one mirrored into it at 0.3-0.7);
- ``dark-ceiling``: a bright floor under a dark ceiling (the upper hemisphere darkened towards
  the zenith by 40-75%, the lower one brightened towards the nadir by 20-70%);
- ``dark``: an underexposed, noisy capture (gain 0.2-0.45, gamma 1.5-2.5, noise sigma 2-5).

*Capture* conditions act on the tilted panorama as delivered: ``jpeg`` (quality 5-20),
``small`` (512 x 256) and ``camera``, a consumer 360 camera's rendering instead of an HDRI's
tone mapping (``camera_render``: a tone curve, white balance and saturation shifts, two-lens
vignetting and the exposure seam between the lenses, sharpening halos, a nadir logo patch,
noise, JPEG at a camera's quality). ``none`` is the plain tilt. A scene and a capture
condition combine as ``scene+capture`` (``tripod+camera``). Pixels: RGB uint8, H x 2H, the
rotation core's frame; radii in degrees from the pole.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np

from service.evaluation import poses
from service.geometry import sphere
from service.io import codecs, pixels

CAP_RADIUS_DEG = (10.0, 40.0)
FILLS = ("black", "grey", "blur")
POLES = ("nadir", "zenith", "both")
SCENE_CONDITIONS = (
    *(f"{pole}-{fill}" for pole in POLES for fill in FILLS),
    "band",
    "tripod",
    "logo",
    "shadow",
    "glossy",
    "dark-ceiling",
    "dark",
)
CAPTURE_CONDITIONS = ("jpeg", "small", "camera")
CONDITIONS = ("none", *SCENE_CONDITIONS, *CAPTURE_CONDITIONS)
SMALL_HW = (256, 512)
LOGO_WORDS = ("360", "TOUR", "VIEW", "HOME", "PHOTO", "REALTY", "STUDIO", "CAM", "PANO", "LIVE")


def _cap_rows(height: int, radius_deg: float) -> int:
    """Rows of an H-row panorama within ``radius_deg`` of a pole (row centres)."""
    latitudes = np.degrees(sphere.latitudes(height))
    return int(np.sum(latitudes > 90.0 - radius_deg))


def _fill(image: np.ndarray, rows: slice, fill: str, rng: np.random.Generator) -> None:
    """Fill ``image[rows]`` in place: black, one grey level, or a blur of the cap and its rim."""
    if fill == "black":
        image[rows] = 0
    elif fill == "grey":
        image[rows] = int(rng.integers(80, 181))
    else:
        height, width = image.shape[:2]
        start, stop, _ = rows.indices(height)
        rim = max(2, (stop - start) // 4)
        lo, hi = max(0, start - rim), min(height, stop + rim)
        sigma = width * rng.uniform(0.03, 0.08)
        band = np.concatenate(
            [image[lo:hi, -width // 4 :], image[lo:hi], image[lo:hi, : width // 4]], 1
        )
        smeared = cv2.GaussianBlur(band, (0, 0), sigmaX=sigma, sigmaY=sigma / 4)
        image[rows] = smeared[start - lo : stop - lo, width // 4 : width // 4 + width]


def _cap(pole: str, fill: str) -> Callable[[np.ndarray, np.random.Generator], np.ndarray]:
    def apply(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        out = image.copy()
        rows = _cap_rows(image.shape[0], rng.uniform(*CAP_RADIUS_DEG))
        if pole in ("zenith", "both"):
            _fill(out, slice(0, rows), fill, rng)
        if pole in ("nadir", "both"):
            _fill(out, slice(image.shape[0] - rows, image.shape[0]), fill, rng)
        return out

    return apply


def _band(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    out = image.copy()
    height = image.shape[0]
    top = _cap_rows(height, rng.uniform(*CAP_RADIUS_DEG))
    bottom = _cap_rows(height, rng.uniform(*CAP_RADIUS_DEG))
    out[:top] = 0
    out[height - bottom :] = 0
    return out


def _tripod(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A dark blob around a point within 3 degrees of the nadir, radius 6-15 degrees with a
    wavy rim, and three legs 1.5-3 degrees wide out to 30-45 degrees from the nadir."""
    out = image.copy()
    height, width = image.shape[:2]
    rows = _cap_rows(height, 50.0)
    d = sphere.equirect_directions(height, width)[height - rows :]
    tilt = math.radians(rng.uniform(0.0, 3.0))
    azimuth = rng.uniform(0.0, 2.0 * math.pi)
    centre = np.array(
        [math.sin(tilt) * math.cos(azimuth), math.sin(tilt) * math.sin(azimuth), -math.cos(tilt)]
    )
    angle = np.degrees(np.arccos(np.clip(d @ centre, -1.0, 1.0)))
    around = np.arctan2(d[..., 1], d[..., 0])
    phase = rng.uniform(0.0, 2.0 * math.pi, 3)
    wave = 1.0 + 0.15 * np.sin(3 * around + phase[0]) + 0.1 * np.sin(5 * around + phase[1])
    mask = angle < rng.uniform(6.0, 15.0) * wave
    reach, leg_width = rng.uniform(30.0, 45.0), rng.uniform(1.5, 3.0)
    for k in range(3):
        leg = phase[2] + 2.0 * math.pi * k / 3.0
        off = np.degrees(np.abs(np.angle(np.exp(1j * (around - leg)))))
        mask |= (angle < reach) & (off * np.sin(np.radians(angle)) < leg_width)
    level = int(rng.integers(15, 70))
    noise = rng.normal(0.0, 4.0, (int(mask.sum()), 1))
    out[height - rows :][mask] = np.clip(level + noise, 0, 255).astype(np.uint8)
    return out


def _nadir_plane(height: int, width: int, radius_deg: float) -> tuple[int, np.ndarray]:
    """The rows within ``radius_deg`` of the nadir and the gnomonic coordinates (rows, W, 2)
    of their pixels on the floor plane one unit below the camera (x, y as the frame's)."""
    rows = _cap_rows(height, radius_deg)
    d = sphere.equirect_directions(height, width)[height - rows :]
    return rows, d[..., :2] / np.maximum(-d[..., 2:3], 1e-6)


def _logo(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A nadir disc of 8-20 degrees: a flat colour, a ring, a word or two across it, turned."""
    out = image.copy()
    height, width = image.shape[:2]
    radius = rng.uniform(8.0, 20.0)
    rows, plane = _nadir_plane(height, width, radius)
    size = 256
    colour = tuple(int(c) for c in rng.integers(0, 256, 3))
    ink = tuple(255 - c for c in colour)
    card = np.zeros((size, size, 3), np.uint8)
    cv2.circle(card, (size // 2, size // 2), size // 2 - 1, colour, -1, cv2.LINE_AA)
    cv2.circle(card, (size // 2, size // 2), int(size * 0.44), ink, 3, cv2.LINE_AA)
    words = rng.choice(LOGO_WORDS, int(rng.integers(1, 3)), replace=False)
    for k, word in enumerate(words):
        (w1, _), _ = cv2.getTextSize(word, cv2.FONT_HERSHEY_DUPLEX, 1.0, 3)
        scale = 0.7 * size / w1 / len(words) ** 0.5
        (w, h), _ = cv2.getTextSize(word, cv2.FONT_HERSHEY_DUPLEX, scale, 3)
        y = size // 2 + h // 2 + (k - (len(words) - 1) / 2) * 1.5 * h
        cv2.putText(card, word, ((size - w) // 2, int(y)), cv2.FONT_HERSHEY_DUPLEX, scale, ink, 3)
    turn = cv2.getRotationMatrix2D((size / 2, size / 2), rng.uniform(0, 360), 1.0)
    card = cv2.warpAffine(card, turn, (size, size), borderValue=colour)
    reach = math.tan(math.radians(radius))
    inside = np.hypot(plane[..., 0], plane[..., 1]) < reach
    # card column along -y, row along -x: readable from above, as in a view straight down
    map_xy = ((-plane[..., ::-1] / reach) * 0.5 + 0.5) * (size - 1)
    drawn = cv2.remap(
        card,
        map_xy[..., 0].astype(np.float32),
        map_xy[..., 1].astype(np.float32),
        cv2.INTER_LINEAR,
    )
    out[height - rows :][inside] = drawn[inside]
    return out


def _shadow(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The photographer's shadow: a soft ellipse on the floor plane from near the nadir out
    to 35-65 degrees from it in a random azimuth, darkening by 30-65%."""
    out = image.astype(np.float32)
    height, width = image.shape[:2]
    far = rng.uniform(35.0, 65.0)
    rows, plane = _nadir_plane(height, width, far + 10.0)
    azimuth = rng.uniform(0.0, 2.0 * math.pi)
    along = plane[..., 0] * math.cos(azimuth) + plane[..., 1] * math.sin(azimuth)
    across = -plane[..., 0] * math.sin(azimuth) + plane[..., 1] * math.cos(azimuth)
    start, end = rng.uniform(-0.15, 0.1), math.tan(math.radians(far))
    centre, half = (start + end) / 2.0, (end - start) / 2.0
    half_width = rng.uniform(0.12, 0.3)
    inside = ((along - centre) / half) ** 2 + (across / half_width) ** 2
    soft = np.clip((1.3 - inside) / 0.6, 0.0, 1.0)
    soft = cv2.GaussianBlur(soft.astype(np.float32), (0, 0), sigmaX=max(1.0, width / 400))
    gain = 1.0 - rng.uniform(0.3, 0.65) * soft
    out[height - rows :] *= gain[..., None]
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def _glossy(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A dark glossy floor: the lower hemisphere darkened and the upper one mirrored into it
    (a reflection about the horizon), blurred a little."""
    x = image.astype(np.float32)
    height, width = image.shape[:2]
    half = height // 2
    mirrored = x[:half][::-1]
    sigma = rng.uniform(0.5, 3.0) * width / 1024.0
    mirrored = cv2.GaussianBlur(mirrored, (0, 0), sigmaX=sigma)
    floor = rng.uniform(0.15, 0.5) * x[height - half :]
    x[height - half :] = floor + rng.uniform(0.3, 0.7) * mirrored
    return np.clip(x + 0.5, 0, 255).astype(np.uint8)


def _dark_ceiling(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A bright floor under a dark ceiling: gains falling to 0.25-0.6 at the zenith and rising
    to 1.2-1.7 at the nadir, smoothly from 1 at the horizon."""
    x = image.astype(np.float32)
    height = image.shape[0]
    lat = np.sin(sphere.latitudes(height)).astype(np.float32)  # 1 zenith .. -1 nadir
    top, bottom = rng.uniform(0.25, 0.6), rng.uniform(1.2, 1.7)
    gain = np.where(lat > 0, 1.0 - (1.0 - top) * lat**2, 1.0 + (bottom - 1.0) * lat**2)
    x *= gain[:, None, None]
    return np.clip(x + 0.5, 0, 255).astype(np.uint8)


def underexpose(
    image: np.ndarray, gain: float, gamma: float, noise_sigma: float, rng: np.random.Generator
) -> np.ndarray:
    """``image`` (RGB uint8) as an underexposed capture: 255 gain (x / 255)^gamma plus Gaussian
    noise of ``noise_sigma`` levels (``dark`` draws the three)."""
    x = image.astype(np.float32) / 255.0
    x = gain * x**gamma * 255.0
    x += rng.normal(0.0, noise_sigma, x.shape).astype(np.float32)
    return np.clip(x + 0.5, 0, 255).astype(np.uint8)


def _dark(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return underexpose(
        image, rng.uniform(0.2, 0.45), rng.uniform(1.5, 2.5), rng.uniform(2.0, 5.0), rng
    )


def _jpeg(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    quality = int(rng.integers(5, 21))
    return codecs.decode_image(codecs.encode_image(image, ".jpg", quality))


def _small(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return pixels.resize_image(image, SMALL_HW)


def camera_render(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``image`` (RGB uint8, as delivered, the camera's frame) rendered as a dual-lens 360
    camera does: exposure 0.7-1.4 and an S-shaped tone curve of contrast 0-0.45 about
    mid-grey, white balance gains 0.85-1.15 (red, blue), saturation 0.7-1.4, the two lenses
    (axes +x and -x) vignetted by 10-35% at their rims with a 0.9-1.1 exposure step between
    them (blended over 4 degrees at the seam), an unsharp mask (amount 0.3-1.5, sigma 1-2.5
    pixels at 1024 columns), a logo disc of 6-15 degrees at the camera's nadir (p 0.4),
    noise of 1-4 levels, JPEG quality 60-95."""
    height, width = image.shape[:2]
    x = (image.astype(np.float32) / 255.0) ** 2.2 * rng.uniform(0.7, 1.4)
    x = np.clip(x, 0.0, 1.0) ** (1.0 / 2.2)
    contrast = rng.uniform(0.0, 0.45)  # below 0.5 the curve stays monotone
    x = x + 2.0 * contrast * x * (1.0 - x) * (2.0 * x - 1.0)  # S-curve about mid-grey
    x *= np.array([rng.uniform(0.85, 1.15), 1.0, rng.uniform(0.85, 1.15)], np.float32)
    grey = x.mean(axis=2, keepdims=True)
    x = grey + rng.uniform(0.7, 1.4) * (x - grey)
    d = sphere.equirect_directions(height, width).astype(np.float32)
    rim = np.degrees(np.arccos(np.clip(np.abs(d[..., 0]), 0.0, 1.0))) / 90.0  # 0 axis, 1 rim
    x *= (1.0 - rng.uniform(0.1, 0.35) * rim**2.5)[..., None]
    seam = np.clip(np.degrees(np.arcsin(np.clip(d[..., 0], -1.0, 1.0))) / 4.0, -1.0, 1.0)
    x *= (1.0 + (rng.uniform(0.9, 1.1) - 1.0) * 0.5 * (1.0 + seam))[..., None]
    sigma = rng.uniform(1.0, 2.5) * width / 1024.0
    blurred = cv2.GaussianBlur(x, (0, 0), sigmaX=sigma)
    x = x + rng.uniform(0.3, 1.5) * (x - blurred)
    if rng.random() < 0.4:
        disc = d[..., 2] < -math.cos(math.radians(rng.uniform(6.0, 15.0)))
        x[disc] = rng.uniform(0.05, 0.9, 3).astype(np.float32)
    x = x * 255.0 + rng.normal(0.0, rng.uniform(1.0, 4.0), x.shape).astype(np.float32)
    out = np.clip(x + 0.5, 0, 255).astype(np.uint8)
    return codecs.decode_image(codecs.encode_image(out, ".jpg", int(rng.integers(60, 96))))


_APPLY: dict[str, Callable[[np.ndarray, np.random.Generator], np.ndarray]] = {
    **{f"{pole}-{fill}": _cap(pole, fill) for pole in POLES for fill in FILLS},
    "band": _band,
    "tripod": _tripod,
    "logo": _logo,
    "shadow": _shadow,
    "glossy": _glossy,
    "dark-ceiling": _dark_ceiling,
    "dark": _dark,
    "jpeg": _jpeg,
    "small": _small,
    "camera": camera_render,
}


def captured(
    upright: np.ndarray,
    v: np.ndarray,
    name: str,
    rng: np.random.Generator,
    hw: tuple[int, int] | None = None,
) -> np.ndarray:
    """The panorama a camera with up vector ``v`` delivers of the ``upright`` one (RGB uint8)
    under condition ``name`` (one of ``CONDITIONS``, or ``scene+capture``); resized to ``hw``
    last when given (``poses.tilt``)."""
    scene_name, capture_name = split_condition(name)
    scene = _APPLY[scene_name](upright, rng) if scene_name else upright
    tilted = poses.tilt(scene, v)
    if capture_name:
        tilted = _APPLY[capture_name](tilted, rng)
    return tilted if hw is None else pixels.resize_image(tilted, hw)


def split_condition(name: str) -> tuple[str | None, str | None]:
    """(scene condition, capture condition) of a condition's name, None for none;
    ``ValueError`` for an unknown name or a combination other than ``scene+capture``."""
    parts = name.split("+")
    if len(parts) == 2 and parts[0] in SCENE_CONDITIONS and parts[1] in CAPTURE_CONDITIONS:
        return parts[0], parts[1]
    if len(parts) == 1 and name in CONDITIONS:
        return (name if name in SCENE_CONDITIONS else None), (
            name if name in CAPTURE_CONDITIONS else None
        )
    raise ValueError(f"condition must be one of {CONDITIONS} or scene+capture. Got {name!r}.")
