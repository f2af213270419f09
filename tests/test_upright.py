"""Upright estimation helpers: angle parametrisation, TTA view maps, robust combination."""

from __future__ import annotations

import math

import numpy as np
import pytest

from service.geometry import sphere
from service.inference import upright


def test_polar_azimuth_round_trip_and_axes():
    np.testing.assert_allclose(
        upright.polar_azimuth_to_vector(np.array([[0.0, 123.0]])), [[0, 0, 1]], atol=1e-12
    )
    np.testing.assert_allclose(
        upright.polar_azimuth_to_vector(np.array([[90.0, 90.0]])), [[0, 1, 0]], atol=1e-12
    )
    v = sphere.fibonacci_upright_vectors(100)
    np.testing.assert_allclose(
        upright.polar_azimuth_to_vector(upright.vector_to_polar_azimuth(v)), v, atol=1e-12
    )
    angles = upright.vector_to_polar_azimuth(v)
    assert angles[:, 0].min() >= 0 and angles[:, 0].max() <= 180
    assert angles[:, 1].min() >= 0 and angles[:, 1].max() < 360


def spot_image(v: np.ndarray, height: int = 64) -> np.ndarray:
    d = sphere.equirect_directions(height, 2 * height)
    spot = (d @ v > math.cos(math.radians(8))).astype(np.uint8) * 255
    return np.repeat(spot[..., None], 3, axis=2)


def spot_direction(image: np.ndarray) -> np.ndarray:
    """An oracle 'model': the centroid direction of the bright spot."""
    height = image.shape[0]
    d = sphere.equirect_directions(height, 2 * height)
    w = image[..., 0].astype(float) * np.cos(sphere.latitudes(height))[:, None]
    return sphere.as_unit_vector((d * w[..., None]).sum(axis=(0, 1)))


def test_shift_mirror_views_map_predictions_back_to_the_input_frame():
    v = sphere.as_unit_vector([0.5, 0.3, 0.81])
    views, back = upright.shift_mirror_views(spot_image(v))
    assert views.shape == (8, 64, 128, 3) and back.shape == (8, 3, 3)
    mapped = np.array([b @ spot_direction(view) for view, b in zip(views, back, strict=True)])
    errors = sphere.angular_error_deg(mapped, v)
    assert np.max(errors) < 1.5
    # the views really differ: without mapping back they disagree by tens of degrees
    raw = np.array([spot_direction(view) for view in views])
    assert np.max(sphere.angular_error_deg(raw, v)) > 20


def test_horizon_views_put_the_direction_on_the_horizon_and_map_back():
    v = sphere.as_unit_vector([0.5, 0.3, 0.81])
    views, back = upright.horizon_views(spot_image(v), v)
    assert views.shape == (16, 64, 128, 3) and back.shape == (16, 3, 3)
    seen = np.array([spot_direction(view) for view in views])
    lon, lat = sphere.direction_to_lonlat(seen)
    assert np.max(np.abs(np.degrees(lat))) < 1.5
    azimuths = np.repeat(upright.HORIZON_VIEW_AZIMUTHS_DEG, len(upright.HORIZON_VIEW_TURNS_DEG))
    azimuth_error = (np.degrees(lon) - azimuths + 180.0) % 360.0 - 180.0
    assert np.max(np.abs(azimuth_error)) < 1.5
    mapped = np.einsum("kij,kj->ki", back, seen)
    assert np.max(sphere.angular_error_deg(mapped, v)) < 1.5
    # each turn is a quarter turn about the view's horizon direction: a spot at u, 40 degrees
    # from v, stays 40 degrees from that direction, and its two views are 90 degrees apart
    u = sphere.axis_angle_matrix(np.cross(v, [0.3, -0.8, 0.2]), np.radians(40.0)) @ v
    spots = np.array([spot_direction(view) for view in upright.horizon_views(spot_image(u), v)[0]])
    targets = np.array([sphere.lonlat_to_direction(np.radians(a), 0.0) for a in azimuths])
    assert np.max(np.abs(sphere.angular_error_deg(spots, targets) - 40.0)) < 1.5
    for k in range(0, 16, 2):
        a, b = (d - (d @ targets[k]) * targets[k] for d in spots[k : k + 2])
        assert abs(np.degrees(np.arccos(a @ b / np.linalg.norm(a) / np.linalg.norm(b))) - 90) < 2


def test_combine_views_is_robust_and_flags_flips():
    rng = np.random.default_rng(0)
    v = sphere.as_unit_vector([0.1, -0.2, 0.97])
    noisy = np.array([sphere.as_unit_vector(v + rng.normal(0, 0.01, 3)) for _ in range(7)])
    outlier = sphere.as_unit_vector([1.0, 0.0, 0.0])
    estimate, spread, flipped = upright.combine_views(np.vstack([noisy, outlier]))
    assert sphere.angular_error_deg(estimate, v) < 1.5
    assert not flipped and spread < 2.0
    estimate, spread, flipped = upright.combine_views(np.vstack([noisy, -v]))
    assert flipped
    assert sphere.angular_error_deg(estimate, v) < 1.5
    mean_pull = sphere.as_unit_vector(np.vstack([noisy, outlier]).mean(axis=0))
    assert sphere.angular_error_deg(mean_pull, v) > 5  # a plain mean is not robust


@pytest.mark.parametrize("bad", [np.zeros((5, 5), np.float64), np.zeros((4, 8, 5), np.uint8)])
def test_preprocess_rejects_bad_images(bad):
    from service.io import pixels

    with pytest.raises(ValueError):
        pixels.to_rgb8(bad)
