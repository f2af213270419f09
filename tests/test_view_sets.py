"""The view sets of perspective depth models: layouts, cutting, overlaps and blending."""

from __future__ import annotations

import math

import numpy as np
import pytest

from service.geometry import sphere, view_sets
from service.geometry.perspective import perspective_pixel_to_direction, perspective_views
from service.geometry.view_sets import DEFAULT_FOV_DEG, ViewSet


def test_the_layouts_are_a_cube_and_the_icosahedrons_faces():
    cube = view_sets.view_forwards(6)
    np.testing.assert_allclose(np.abs(cube).sum(axis=1), 1.0)  # the six axes
    assert {tuple(v) for v in cube.round(6)} == {
        (1, 0, 0),
        (-1, 0, 0),
        (0, 1, 0),
        (0, -1, 0),
        (0, 0, 1),
        (0, 0, -1),
    }
    # an icosahedron with vertices at the poles: its faces' centres sit at +-(90 - 37.38) and
    # +-(90 - 79.19) degrees of latitude, five at each (the angles of its face centres from a
    # vertex: atan(3 - sqrt 5) ... of the regular solid, 37.377 and 79.188 degrees)
    faces = view_forwards_latitudes(20)
    np.testing.assert_allclose(sorted(set(faces.round(2))), [-52.62, -10.81, 10.81, 52.62])
    assert all(np.sum(np.isclose(faces, lat, atol=0.01)) == 5 for lat in (-52.62, 10.81))
    for count in (20, 80):
        forwards = view_sets.view_forwards(count)
        assert len(forwards) == count
        np.testing.assert_allclose(np.linalg.norm(forwards, axis=1), 1.0)
        # spread evenly: every view's nearest neighbour lies at about the same angle
        angles = np.degrees(np.arccos(np.clip(forwards @ forwards.T, -1, 1)))
        np.fill_diagonal(angles, 180.0)
        nearest = angles.min(axis=1)
        assert nearest.max() / nearest.min() < 1.25


def view_forwards_latitudes(count: int) -> np.ndarray:
    return np.degrees(np.arcsin(view_sets.view_forwards(count)[:, 2]))


@pytest.mark.parametrize("forward", [[1, 0, 0], [0.3, -0.8, 0.5], [0, 0, 1], [0, 0, -1]])
def test_each_view_is_upright(forward):
    rotation = view_sets.upright_rotation(np.array(forward, float))
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    np.testing.assert_allclose(rotation[:, 0], np.array(forward) / np.linalg.norm(forward))
    assert abs(rotation[2, 1]) < 1e-12  # its left is horizontal: no roll
    if abs(forward[2]) < 1:
        assert rotation[2, 2] > 0  # its image up points up


@pytest.mark.parametrize("count", view_sets.VIEW_COUNTS)
def test_the_views_of_each_layout_cover_the_whole_sphere(count):
    views = ViewSet(count, DEFAULT_FOV_DEG[count], 64, 64)
    directions = sphere.fibonacci_upright_vectors(5000)
    u, r, ahead = views.project(directions)
    covered = views.inside(u, r, ahead, 0.0).sum(axis=0)
    assert covered.min() >= 1
    assert np.mean(covered >= 2) > 0.3  # a good part of it twice: room to align the views


def test_projection_inverts_the_pixel_directions():
    views = ViewSet(20, 90.0, 48, 64)
    rows, cols = np.mgrid[0:48, 0:64]
    for k in (0, 7, 19):
        d = views.directions[k].reshape(-1, 3).astype(np.float64)
        u, r, ahead = views.project(d)
        assert ahead[k].all()
        np.testing.assert_allclose(u[k], cols.ravel(), atol=1e-3)
        np.testing.assert_allclose(r[k], rows.ravel(), atol=1e-3)
    cosines = views.ray_cosines
    np.testing.assert_allclose(cosines, (views.directions[3] @ views.rotations[3][:, 0]), atol=1e-6)
    assert cosines.max() < 1.0 and cosines.min() > math.cos(math.radians(60))


def test_cut_views_are_the_perspective_views_of_the_core():
    rows, cols = np.mgrid[0:64, 0:128]
    image = np.stack([100 + 80 * np.sin(cols / 7.0 + c) * np.cos(rows / 5.0) for c in range(3)], -1)
    image = image.astype(np.uint8)  # a smooth pattern: 1/32-pixel maps change it by a level
    views = ViewSet(6, 110.0, 40, 40)
    cut, source = view_sets.cut_views(image, views)
    assert source is image  # not denser than the views: cut as it is
    for k in range(6):
        expected = perspective_views(image, views.rotations[k][None], 110.0, (40, 40))[0]
        assert np.abs(cut[k].astype(int) - expected.astype(int)).max() <= 1


def test_a_panorama_much_denser_than_the_views_is_shrunk_first():
    views = ViewSet(20, 90.0, 32, 32)
    width = view_sets.prefilter_width(views)
    big = np.zeros((2 * width, 4 * width, 3), np.uint8)
    big[:, ::2] = 255  # a pattern finer than the views: aliasing would show it
    cut, source = view_sets.cut_views(big, views)
    assert source.shape[1] == width
    assert np.abs(cut.astype(float) - 127.5).max() < 8  # averaged, not aliased


def test_overlap_samples_see_one_direction_from_both_views():
    views = ViewSet(20, 90.0, 64, 64)
    overlaps = view_sets.overlaps(views, 4000)
    assert overlaps.pairs >= 20 * 3 // 2  # every view overlaps at least three others
    assert (overlaps.first < overlaps.second).all()
    for which, index, weight in (
        (overlaps.first, overlaps.first_index, overlaps.first_weight),
        (overlaps.second, overlaps.second_index, overlaps.second_weight),
    ):
        np.testing.assert_allclose(weight.sum(axis=1), 1.0, atol=1e-6)
        k, pixel = np.divmod(index[:, 0], 64 * 64)
        assert (k == which).all()
        # the bilinear sample's position back to a direction: the overlap's direction
        r0, u0 = np.divmod(pixel, 64)
        u = u0 + weight[:, 1] + weight[:, 3]
        r = r0 + weight[:, 2] + weight[:, 3]
        for view in (which[0], which[-1]):
            at = which == view
            d = perspective_pixel_to_direction(u[at], r[at], views.rotations[view], 90.0, 64, 64)
            assert (
                np.degrees(np.arccos(np.clip(np.sum(d * overlaps.directions[at], 1), -1, 1))).max()
                < 0.05
            )


def test_blend_gives_back_a_field_seen_by_every_view():
    views = ViewSet(20, 90.0, 96, 96)

    def field(d: np.ndarray) -> np.ndarray:  # a smooth positive function on the sphere
        return (3.0 + d[..., 0] + 0.5 * d[..., 1] * d[..., 2]).astype(np.float32)

    values = field(views.directions.astype(np.float64))
    out = view_sets.blend(values, views, (128, 256))
    truth = field(sphere.equirect_directions(128, 256))
    assert np.abs(out / truth - 1).max() < 2e-3
    # one view's values wrong: it shows only where its weight is, fading to its border
    wrong = values.copy()
    wrong[4] *= 1.1
    out = view_sets.blend(wrong, views, (128, 256))
    error = out / truth - 1
    assert error.max() < 0.1 and error.max() > 0.02 and np.median(np.abs(error)) < 1e-3
    # an invalid view (0) never bleeds into the blend; where no view is valid the blend is 0
    holes = values.copy()
    holes[:10] = 0.0
    out = view_sets.blend(holes, views, (128, 256))
    seen = out > 0
    assert np.abs(out[seen] / truth[seen] - 1).max() < 5e-3
    assert not seen.all() and seen.mean() > 0.3


def test_blend_threads_give_the_same_answer():
    views = ViewSet(6, 110.0, 64, 64)
    values = np.random.default_rng(0).uniform(1, 2, (6, 64, 64)).astype(np.float32)
    one = view_sets.blend(values, views, (64, 128), threads=1)
    np.testing.assert_array_equal(one, view_sets.blend(values, views, (64, 128), threads=2))


def test_feathering_falls_to_zero_at_the_border():
    views = ViewSet(20, 90.0, 32, 32)
    weights = views.feather_weights
    assert weights.max() == weights[15:17, 15:17].max() and weights.max() > 0.99
    assert max(weights[0].max(), weights[-1].max(), weights[:, 0].max()) < 0.05
    assert (views.feather(np.array([-0.5, 31.5]), np.array([16.0, 16.0])) == 0).all()


def test_view_borders_lie_where_a_view_ends():
    views = ViewSet(6, 110.0, 32, 32)
    near, inside = view_sets.view_borders(views, (64, 128), band=1, margin=3)
    assert near.any() and inside.any() and not (near & inside).any()
    d = sphere.equirect_directions(64, 128).reshape(-1, 3)
    u, r, ahead = views.project(d)
    within = views.inside(u, r, ahead, -0.5).reshape(6, 64, 128)
    # which views hold a pixel changes between neighbours only near a border
    changes = np.zeros((64, 128), bool)
    for axis, shift in ((0, 1), (0, -1), (1, 1), (1, -1)):
        moved = np.roll(within, shift, axis=axis + 1)
        changes |= (moved != within).any(axis=0)
    changes[[0, -1]] = False  # rows past the poles do not neighbour
    assert changes.any() and not (changes & inside).any()
    assert (changes <= near | np.roll(near, 1, 0) | np.roll(near, 1, 1)).all()
