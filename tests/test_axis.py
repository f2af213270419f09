"""AxisUp's test-time views: each view's axes map back onto the input's exactly."""

from __future__ import annotations

import numpy as np
import pytest

from service.geometry import sphere
from service.inference.axis import AXES, axis_permutation, exact_axis_views


def spot_image(direction: np.ndarray, height: int = 32) -> np.ndarray:
    """A white spot around ``direction`` on black, RGB uint8, H x 2H."""
    d = sphere.equirect_directions(height, 2 * height)
    bright = (d @ direction) > np.cos(np.radians(12.0))
    return np.repeat((bright * 255).astype(np.uint8)[..., None], 3, axis=2)


def spot_direction(image: np.ndarray) -> np.ndarray:
    d = sphere.equirect_directions(*image.shape[:2])
    return sphere.as_unit_vector(d[image[..., 0] > 128].mean(axis=0))


@pytest.mark.parametrize("j", range(6))
def test_each_views_axis_is_the_input_axis_its_permutation_names(j):
    views, perms = exact_axis_views(spot_image(AXES[j]))
    assert len(views) == 8 and len(set(map(tuple, perms))) == 8  # eight different views
    for view, perm in zip(views, perms, strict=True):
        k = int(np.argmax(AXES @ spot_direction(view)))  # the spot's axis in the view
        assert perm[k] == j


def test_the_first_views_are_identity_and_mirror():
    image = spot_image(AXES[2])
    views, perms = exact_axis_views(image, 2)
    np.testing.assert_array_equal(views[0], image)
    np.testing.assert_array_equal(views[1], image[:, ::-1])
    np.testing.assert_array_equal(perms[0], np.arange(6))
    assert list(axis_permutation(sphere.MIRROR)) == [0, 1, 3, 2, 4, 5]
