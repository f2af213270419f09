"""AxisUp's test-time views: each view's axes map back onto the input's exactly."""

from __future__ import annotations

import numpy as np
import pytest

from service.geometry import sphere
from service.inference.axis import (
    AXES,
    AxisClassifier,
    AxisViews,
    axis_permutation,
    exact_axis_views,
)
from service.synthetic import generate
from tests.conftest import MODELS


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


@pytest.mark.parametrize("first", [1, 2])  # the service's first view alone, or two
def test_the_early_exit_answers_with_the_first_views_only_when_they_are_sure(first):
    axis = AxisClassifier.from_models_dir(MODELS, threads=1)
    image = generate(12, height=128, kind="indoor").rgb
    head, eight = axis.decide(image, AxisViews(first)), axis.decide(image, AxisViews(8))
    assert not np.allclose(head.probabilities, eight.probabilities)
    early = axis.decide(image, AxisViews(8, first=first, sure=0.0))  # always sure enough
    np.testing.assert_allclose(early.probabilities, head.probabilities, atol=1e-6)
    never = axis.decide(image, AxisViews(8, first=first, sure=1.01))  # never sure enough
    np.testing.assert_allclose(never.probabilities, eight.probabilities, atol=1e-6)
    assert np.isclose(eight.probabilities.sum(), 1.0)
