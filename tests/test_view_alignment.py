"""Views made one depth: each view's scale and shift solved on the overlaps and the floor."""

from __future__ import annotations

import numpy as np
import pytest

from service import synthetic
from service.geometry import view_sets
from service.geometry.view_sets import ViewSet
from service.pipeline.view_alignment import align_views, floor_line

VIEWS = ViewSet(20, 90.0, 96, 96)


@pytest.fixture(scope="module")
def room_views() -> np.ndarray:
    """The true distances (20, 96, 96) a synthetic room shows in the icosahedron's views."""
    depth = synthetic.generate(4_000_017, 256, "indoor").depth
    return view_sets.cut_views(depth, VIEWS)[0]


def model_output(distances: np.ndarray, planar: bool, inverse: bool, seed: int):
    """What a model would answer: the views' (planar) depth or its inverse, each view with a
    scale in [0.5, 2] and a shift of up to 20% of its range of its own, 1% noise; and the
    scales and shifts drawn."""
    rng = np.random.default_rng(seed)
    truth = distances * (VIEWS.ray_cosines if planar else 1.0)
    truth = 1.0 / truth if inverse else truth
    scales = np.exp(rng.uniform(np.log(0.5), np.log(2.0), len(truth)))
    spans = truth.max(axis=(1, 2)) - truth.min(axis=(1, 2))
    shifts = rng.uniform(-0.2, 0.2, len(truth)) * spans * scales
    noise = 1.0 + 0.01 * rng.standard_normal(truth.shape)
    output = scales[:, None, None] * truth * noise + shifts[:, None, None]
    return output.astype(np.float32), scales, shifts


def factor(planar: bool, inverse: bool) -> np.ndarray | float:
    if not planar:
        return 1.0
    return VIEWS.ray_cosines if inverse else 1.0 / VIEWS.ray_cosines


@pytest.mark.parametrize("planar, inverse", [(True, True), (True, False), (False, True)])
def test_affine_views_are_solved_on_their_overlaps_and_the_floor(room_views, planar, inverse):
    output, scales, shifts = model_output(room_views, planar, inverse, seed=3)
    usable = np.ones(output.shape, bool)
    k = factor(planar, inverse)
    up = VIEWS.directions[..., 2]
    found = align_views(output, usable, k, up, "affine", inverse, view_sets.overlaps(VIEWS))
    assert found.shift_source == "floor" and found.floor_views >= 5
    # the truth is a * output + b = lambda * truth for one lambda: a = lambda / s, b = -a t
    ratio = found.scales * scales
    assert np.abs(ratio / np.median(ratio) - 1).max() < 0.02
    lam = np.median(ratio)
    expected_shift = -found.scales * shifts
    span = np.abs(found.scales[:, None, None] * output).mean(axis=(1, 2))
    assert np.abs(found.shifts - expected_shift).max() < 0.01 * span.max()
    assert found.overlap_residual < 0.02 and found.pairs == view_sets.overlaps(VIEWS).pairs
    # and the views' values along the ray agree with the truth up to that one lambda
    ray = (found.scales[:, None, None] * output + found.shifts[:, None, None]) * k
    truth = 1.0 / room_views if inverse else room_views
    assert np.median(np.abs(ray / (lam * truth) - 1)) < 0.01


def test_without_a_floor_the_shifts_are_held_at_zero_and_the_answer_says_so(room_views):
    output, _, _ = model_output(room_views, True, True, seed=4)
    up = VIEWS.directions[..., 2]
    usable = up > -0.3  # nothing below the horizon is usable: no floor in view
    overlaps = view_sets.overlaps(VIEWS)
    found = align_views(output, usable, VIEWS.ray_cosines, up, "affine", True, overlaps)
    assert found.shift_source == "assumed_zero" and found.floor_views == 0


def test_scale_only_views_get_their_relative_scales(room_views):
    rng = np.random.default_rng(5)
    scales = np.exp(rng.uniform(-0.7, 0.7, 20))
    output = (scales[:, None, None] * room_views).astype(np.float32)
    usable = np.ones(output.shape, bool)
    usable[3] = False  # one view says nothing: it keeps scale 1 and does not disturb the rest
    found = align_views(
        output, usable, 1.0, VIEWS.directions[..., 2], "scale", False, view_sets.overlaps(VIEWS)
    )
    ratio = np.delete(found.scales * scales, 3)
    assert np.abs(ratio / ratio[0] - 1).max() < 1e-3
    assert found.shift_source == "none" and (found.shifts == 0).all()
    assert found.scales[3] == 1.0
    none = align_views(output, usable, 1.0, VIEWS.directions[..., 2], "none", False)
    assert (none.scales == 1).all() and (none.shifts == 0).all()


def test_the_floor_line_is_found_among_other_surfaces():
    rng = np.random.default_rng(6)
    phi = rng.uniform(0.4, 1.0, 3000)
    y = 0.8 * phi - 0.15  # a floor whose output has a shift of -0.15
    clutter = rng.random(3000) < 0.35  # a third of the pixels on things standing on it
    y[clutter] += rng.uniform(0.05, 0.6, clutter.sum())
    line = floor_line(y * (1 + 0.01 * rng.standard_normal(3000)), phi)
    assert line is not None and line.intercept == pytest.approx(-0.15, abs=0.01)
    assert line.slope == pytest.approx(0.8, rel=0.02) and line.inliers > 1500
    assert floor_line(rng.uniform(0, 1, 3000), phi) is None  # no line in noise
    assert floor_line(y[:40], phi[:40]) is None  # too few
