"""Tests of the rotation core against closed-form ground truth (docs/conventions.md)."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.geometry import perspective, resample, sphere


def smooth_field(directions: np.ndarray) -> np.ndarray:
    """A smooth function of the direction (no seam, no pole singularity), values in [0, 1]."""
    x, y, z = directions[..., 0], directions[..., 1], directions[..., 2]
    return (0.5 + 0.2 * x + 0.15 * y * z + 0.25 * (x * x - y * y) * 0.5 + 0.1 * z).astype(
        np.float32
    )


def render(height: int, rotation: np.ndarray | None = None) -> np.ndarray:
    """The field seen by an H x 2H panorama: out(d) = field(R^T d)."""
    d = sphere.equirect_directions(height, 2 * height)
    if rotation is not None:
        d = d @ rotation  # row vectors: d @ R == (R^T d)^T
    return smooth_field(d)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


# ---------------------------------------------------------------- conventions -------------


def test_pixel_lonlat_direction_conventions():
    width, height = 8, 4
    lam, phi = sphere.pixel_to_lonlat(np.arange(width), np.zeros(width), width, height)
    assert lam[0] == pytest.approx(-math.pi + math.pi / 8)
    assert phi[0] == pytest.approx(math.pi / 2 - math.pi / 8)
    # column W/4 looks along +y (left), the image centre along +x, row 0 towards +z.
    centre = sphere.lonlat_to_direction(*sphere.pixel_to_lonlat(3.5, 1.5, width, height))
    np.testing.assert_allclose(centre, [1.0, 0.0, 0.0], atol=1e-12)
    left = sphere.lonlat_to_direction(*sphere.pixel_to_lonlat(width / 4 - 0.5, 1.5, width, height))
    np.testing.assert_allclose(left, [0.0, 1.0, 0.0], atol=1e-12)
    up = sphere.lonlat_to_direction(0.0, math.pi / 2)
    np.testing.assert_allclose(up, [0.0, 0.0, 1.0], atol=1e-12)


def test_pixel_lonlat_round_trip():
    rng = np.random.default_rng(1)
    u, r = rng.uniform(-0.5, 511.5, 100), rng.uniform(-0.5, 255.5, 100)
    lam, phi = sphere.pixel_to_lonlat(u, r, 512, 256)
    d = sphere.lonlat_to_direction(lam, phi)
    u2, r2 = sphere.lonlat_to_pixel(*sphere.direction_to_lonlat(d), 512, 256)
    np.testing.assert_allclose(u2, u, atol=1e-9)
    np.testing.assert_allclose(r2, r, atol=1e-9)


def test_equirect_directions_are_unit_and_match_formula():
    d = sphere.equirect_directions(4, 8)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-12)
    lam, phi = sphere.pixel_to_lonlat(5, 2, 8, 4)
    np.testing.assert_allclose(d[2, 5], sphere.lonlat_to_direction(lam, phi), atol=1e-12)


@pytest.mark.parametrize(
    "v", [(0, 0, 1), (1, 0, 0), (0, 1, 0), (0.3, -0.4, 0.866), (0.1, 0.2, -0.97), (1e-9, 0, -1)]
)
def test_align_rotation_maps_v_to_up_with_smallest_angle(v):
    q = sphere.align_rotation(v)
    unit = np.asarray(v, float) / np.linalg.norm(v)
    np.testing.assert_allclose(q @ unit, [0, 0, 1], atol=1e-9)
    np.testing.assert_allclose(q @ q.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(q) == pytest.approx(1.0)
    # smallest rotation: its angle equals the tilt of v
    angle = math.degrees(math.acos(np.clip((np.trace(q) - 1) / 2, -1, 1)))
    assert angle == pytest.approx(sphere.tilt_deg(v), abs=1e-6)


def test_align_rotation_special_cases():
    np.testing.assert_array_equal(sphere.align_rotation([0, 0, 1]), np.eye(3))
    np.testing.assert_array_equal(sphere.align_rotation([0, 0, -1]), np.diag([1.0, -1.0, -1.0]))
    np.testing.assert_array_equal(sphere.align_rotation([0, 0, -3]), np.diag([1.0, -1.0, -1.0]))


@pytest.mark.parametrize("bad", [[0, 0, 0], [np.nan, 0, 1], [np.inf, 0, 0], [1, 0], [[1, 0, 0]]])
def test_bad_vectors_raise(bad):
    with pytest.raises(ValueError, match="upright vector"):
        sphere.align_rotation(bad)


def test_pitch_roll_round_trip_and_known_values():
    np.testing.assert_allclose(sphere.pitch_roll_to_vector(0, 0), [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(sphere.pitch_roll_to_vector(90, 0), [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(sphere.pitch_roll_to_vector(0, 90), [0, -1, 0], atol=1e-15)
    assert sphere.vector_to_pitch_roll([0, 0, -1]) == (0.0, 180.0)
    rng = np.random.default_rng(2)
    for pitch, roll in zip(rng.uniform(-89, 89, 200), rng.uniform(-179.9, 180, 200), strict=True):
        p2, r2 = sphere.vector_to_pitch_roll(sphere.pitch_roll_to_vector(pitch, roll))
        assert p2 == pytest.approx(pitch, abs=1e-9)
        assert r2 == pytest.approx(roll, abs=1e-9)
    for v in sphere.fibonacci_upright_vectors(50):
        np.testing.assert_allclose(
            sphere.pitch_roll_to_vector(*sphere.vector_to_pitch_roll(v)), v, atol=1e-12
        )


def test_fibonacci_lattice_is_balanced():
    v = sphere.fibonacci_upright_vectors(2000)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-12)
    tilt = np.degrees(np.arccos(v[:, 2]))
    # equal areas: the share of tilts below t is (1 - cos t) / 2
    for t in (30, 60, 90, 120, 150):
        assert np.mean(tilt < t) == pytest.approx((1 - math.cos(math.radians(t))) / 2, abs=2e-3)
    assert abs(v.mean(axis=0)).max() < 5e-3
    nearest = np.sort(np.degrees(np.arccos(np.clip(v @ v.T, -1, 1))), axis=1)[:, 1]
    assert nearest.min() > 0.5 * nearest.mean()
    with pytest.raises(ValueError):
        sphere.fibonacci_upright_vectors(0)


def test_angular_error_accurate_at_extremes():
    a = np.array([1.0, 0.0, 0.0])
    assert sphere.angular_error_deg(a, a) == 0.0
    assert sphere.angular_error_deg(a, -a) == pytest.approx(180.0)
    tiny = np.array([1.0, 1e-9, 0.0])
    assert sphere.angular_error_deg(a, tiny) == pytest.approx(math.degrees(1e-9), rel=1e-6)
    batch = sphere.angular_error_deg(np.tile(a, (3, 1)), np.eye(3))
    np.testing.assert_allclose(batch, [0, 90, 90], atol=1e-12)


# ---------------------------------------------------------------- image rotation ----------


@pytest.mark.parametrize("pitch_roll", [(35.0, -20.0), (-70.0, 130.0)])
def test_rotation_matches_analytic_image(pitch_roll):
    """Rotating a rendered field equals rendering the rotated field (bilinear, 256x512)."""
    height = 256
    rotation = sphere.align_rotation(sphere.pitch_roll_to_vector(*pitch_roll))
    got = resample.rotate(render(height), rotation)
    want = render(height, rotation)
    err = np.abs(got - want)
    # bilinear error of a field with second derivatives ~1 per rad^2 at 0.7 degree pixels
    assert err.max() < 1e-4
    assert err.mean() < 2e-5
    # OpenCV's cubic kernel (a = -0.75) is only first-order accurate: a looser bound
    cubic = resample.rotate(render(height), rotation, interpolation="bicubic")
    assert np.abs(cubic - want).max() < 1e-3
    lanczos = resample.rotate(render(height), rotation, interpolation="lanczos")
    assert np.abs(lanczos - want).max() < 5e-4


def test_output_size_may_differ():
    rotation = sphere.align_rotation(sphere.pitch_roll_to_vector(20, 10))
    got = resample.rotate(render(256), rotation, out_hw=(64, 128))
    assert got.shape == (64, 128)
    assert np.abs(got - render(64, rotation)).max() < 2e-3


def test_round_trip_smooth_image():
    rotation = sphere.align_rotation(sphere.pitch_roll_to_vector(50, 75))
    image = render(256)
    back = resample.rotate(resample.rotate(image, rotation), rotation.T)
    # two bilinear resamplings of a smooth field at 256 rows: below 2e-4 everywhere
    assert np.abs(back - image).max() < 2e-4


def test_seam_is_continuous():
    """The columns either side of +-180 degrees differ no more than interior neighbours."""
    rotation = sphere.align_rotation(sphere.pitch_roll_to_vector(40, 25))
    out = resample.rotate(render(128), rotation)
    seam = np.abs(out[:, 0] - out[:, -1]).max()
    interior = np.abs(np.diff(out, axis=1)).max()
    assert seam <= interior * 1.05


def test_pole_continuity():
    """Near a pole, pixels half a turn apart see nearby directions: values nearly equal."""
    height = 128
    rotation = sphere.align_rotation(sphere.pitch_roll_to_vector(30, 0))
    # the source pole region is read by the rotated image: compare with analytic truth there
    out = resample.rotate(render(height), rotation)
    want = render(height, rotation)
    src = sphere.equirect_directions(height, 2 * height) @ rotation
    near_pole = np.abs(src[..., 2]) > math.cos(math.radians(2.0))
    assert near_pole.sum() > 20
    assert np.abs(out - want)[near_pole].max() < 2e-3
    # the first row of an image is one ring around the pole: smooth across it
    ring = resample.rotate(render(height), np.eye(3), out_hw=(height, 2 * height))[0]
    assert np.ptp(ring) < 0.05


def test_sample_across_pole_uses_opposite_meridian():
    """A half-pixel tilt moves samples across the pole onto the opposite meridian."""
    height = 64
    image = np.zeros((height, 2 * height), np.float32)
    image[0, :height] = 1.0  # the left half of the top ring
    rotation = sphere.axis_angle_matrix([0, 1, 0], math.radians(0.5 * 180 / height))
    out = resample.rotate(image, rotation)
    # values only appear on the top rows, on both meridians, nowhere at the bottom
    assert out[:3].max() > 0.2
    assert out[-3:].max() == 0.0


def test_up_down_and_half_turns():
    image = render(64)
    np.testing.assert_array_equal(resample.rotate(image, sphere.align_rotation([0, 0, 1])), image)
    flipped = resample.rotate(image, sphere.align_rotation([0, 0, -1]))
    want = render(64, np.diag([1.0, -1.0, -1.0]))
    assert np.abs(flipped - want).max() < 2e-3
    # 180 degree yaw is an exact half-width column shift
    half = resample.rotate(image, sphere.yaw_matrix(math.pi))
    np.testing.assert_array_equal(half, np.roll(image, 64, axis=1))
    # applying the flip twice is the identity up to interpolation
    twice = resample.rotate(flipped, sphere.align_rotation([0, 0, -1]))
    assert np.abs(twice - image).max() < 2e-3


def test_yaw_by_whole_columns_is_exact_shift():
    rng = np.random.default_rng(3)
    image = rng.integers(0, 65535, (32, 64, 3), dtype=np.uint16)
    for shift in (1, 5, -7, 63):
        rotation = sphere.yaw_matrix(-2 * math.pi * shift / 64)
        np.testing.assert_array_equal(
            resample.rotate(image, rotation), np.roll(image, shift, axis=1)
        )
    # and it agrees with the general resampling path
    general = resample.rotate(
        render(64), sphere.yaw_matrix(-2 * math.pi * 3 / 128), out_hw=(64, 129 - 1)
    )
    np.testing.assert_array_equal(general, np.roll(render(64), 3, axis=1))
    fractional = resample.rotate(render(64), sphere.yaw_matrix(-2 * math.pi * 3.5 / 128))
    assert np.abs(fractional - render(64, sphere.yaw_matrix(-2 * math.pi * 3.5 / 128))).max() < 2e-3


def test_column_shift_and_mirror_move_the_up_vector_as_stated():
    """Label maps of the free augmentations: a point marked at v moves to R v / MIRROR v."""
    height = 64
    v = sphere.as_unit_vector([0.4, -0.5, 0.77])
    d = sphere.equirect_directions(height, 2 * height)
    spot = (d @ v > math.cos(math.radians(6))).astype(np.float32)

    def centroid(img: np.ndarray) -> np.ndarray:
        w = (img * np.cos(sphere.latitudes(height))[:, None])[..., None]
        return sphere.as_unit_vector((d * w).sum(axis=(0, 1)))

    for shift in (7, -20):
        moved = np.roll(spot, shift, axis=1)
        want = sphere.column_shift_rotation(shift, 2 * height) @ v
        assert sphere.angular_error_deg(centroid(moved), want) < 1.5  # a 2.8 deg column step
        np.testing.assert_array_equal(
            resample.rotate(spot, sphere.column_shift_rotation(shift, 128)), moved
        )
    mirrored = spot[:, ::-1]
    assert sphere.angular_error_deg(centroid(mirrored), sphere.MIRROR @ v) < 1.5


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
@pytest.mark.parametrize("channels", [None, 1, 2, 3, 4])
def test_dtype_channels_and_range_preserved(dtype, channels):
    rng = np.random.default_rng(4)
    shape = (32, 64) if channels is None else (32, 64, channels)
    hi = {np.uint8: 255, np.uint16: 65535, np.float32: 1.0}[dtype]
    image = (rng.uniform(0.2, 0.8, shape) * hi).astype(dtype)
    rotation = sphere.align_rotation(sphere.pitch_roll_to_vector(33, 44))
    for interpolation in ("nearest", "bilinear", "bicubic", "lanczos"):
        out = resample.rotate(image, rotation, interpolation=interpolation)
        assert out.dtype == image.dtype and out.shape == image.shape
        if interpolation in ("nearest", "bilinear") or dtype == np.float32:
            assert out.min() >= image.min() and out.max() <= image.max()
    nearest = resample.rotate(image, rotation, interpolation="nearest")
    assert set(np.unique(nearest)) <= set(np.unique(image))


@pytest.mark.parametrize(
    "image, message",
    [
        (np.zeros((32, 63), np.uint8), "W = 2H"),
        (np.zeros((32, 32), np.uint8), "W = 2H"),
        (np.zeros((0, 0), np.uint8), "W = 2H"),
        (np.zeros((32, 64), np.int32), "dtype"),
        (np.zeros((32, 64), np.float64), "dtype"),
        (np.zeros((32, 64, 5), np.uint8), "shape"),
        (np.zeros(64, np.uint8), "shape"),
    ],
)
def test_invalid_images_raise(image, message):
    with pytest.raises(ValueError, match=message):
        resample.rotate(image, np.eye(3))


def test_invalid_rotation_and_options_raise():
    image = np.zeros((32, 64), np.uint8)
    with pytest.raises(ValueError, match="3x3"):
        resample.rotate(image, np.eye(2))
    with pytest.raises(ValueError, match="proper rotation"):
        resample.rotate(image, np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="proper rotation"):
        resample.rotate(image, 1.0001 * np.eye(3))
    resample.rotate(image, np.eye(3) + 1e-8)  # rounding noise is no error
    with pytest.raises(ValueError, match="finite"):
        resample.rotate(image, np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match="interpolation"):
        resample.rotate(image, np.eye(3), interpolation="area")
    with pytest.raises(ValueError, match="positive"):
        resample.rotate(image, np.eye(3), out_hw=(0, 10))


@settings(max_examples=40, deadline=None)
@given(
    height=st.integers(4, 96),
    quaternion=st.tuples(*[st.floats(-1, 1) for _ in range(4)]).filter(
        lambda q: sum(c * c for c in q) > 1e-3
    ),
)
def test_property_random_rotations_and_sizes(height, quaternion):
    q = np.asarray(quaternion) / np.linalg.norm(quaternion)
    w, x, y, z = q
    rotation = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    image = render(height)
    out = resample.rotate(image, rotation)
    assert out.shape == image.shape
    assert np.isfinite(out).all()
    assert out.min() >= image.min() - 1e-6 and out.max() <= image.max() + 1e-6
    # interpolation error shrinks with resolution: one pixel of the field's gradient bounds it
    pixel = math.pi / height
    assert np.abs(out - render(height, rotation)).max() < 0.5 * pixel + 1e-3
    # the sampling map points where the formula says
    u, v = resample.sampling_map(rotation, (height, 2 * height), (height, 2 * height))
    src = sphere.equirect_directions(height, 2 * height) @ rotation
    u_want, v_want = sphere.lonlat_to_pixel(*sphere.direction_to_lonlat(src), 2 * height, height)
    du = (u - u_want + height) % (2 * height) - height
    ok = np.abs(src[..., 2]) < 0.999  # longitude is ill-defined at the poles
    assert np.abs(du[ok]).max() < 0.01 and np.abs(v - v_want).max() < 0.01


# ---------------------------------------------------------------- depth and labels --------


def depth_step_scene(height: int) -> np.ndarray:
    """Background at 5 m, a foreground disc at 2 m, an invalid (0) patch: sharp edges."""
    d = sphere.equirect_directions(height, 2 * height)
    depth = np.full(d.shape[:2], 5.0, np.float32)
    depth[d @ np.array([0.6, 0.0, 0.8]) > math.cos(math.radians(25))] = 2.0
    depth[d @ np.array([0.0, -0.7071, -0.7071]) > math.cos(math.radians(15))] = 0.0
    return depth


def test_depth_rotation_has_no_flying_pixels():
    rng = np.random.default_rng(5)
    depth = depth_step_scene(128)
    for _ in range(8):
        rotation = random_rotation(rng)
        out = resample.rotate_depth(depth, rotation)
        assert out.dtype == np.float32 and out.shape == depth.shape
        values = np.unique(out)
        # only the input's values (up to float rounding of bilinear on equal values)
        close = np.min(np.abs(values[:, None] - np.array([0.0, 2.0, 5.0])[None, :]), axis=1)
        assert close.max() < 1e-5, values[close >= 1e-5][:10]
    # bilinear would have blended them: the check above is able to fail
    blended = resample.rotate(depth, random_rotation(rng))
    assert np.any((blended > 2.01) & (blended < 4.99))


def test_depth_invalid_does_not_bleed_and_smooth_depth_interpolates():
    height = 128
    d = sphere.equirect_directions(height, 2 * height)
    smooth = (3.0 + d[..., 0] * 0.5).astype(np.float32)
    rotation = sphere.align_rotation(sphere.pitch_roll_to_vector(25, -15))
    out = resample.rotate_depth(smooth, rotation)
    want = (3.0 + (d @ rotation)[..., 0] * 0.5).astype(np.float32)
    assert np.abs(out - want).max() < 2e-3  # bilinear quality on a smooth surface
    holes = smooth.copy()
    holes[40:60, 100:140] = 0.0
    out = resample.rotate_depth(holes, rotation)
    valid = out > 0
    # every valid output is within the valid range; zeros stay zeros, never small values
    assert out[valid].min() >= smooth.min() - 1e-4
    assert not np.any((out > 0) & (out < 2.4))


def test_depth_yaw_exact_and_bad_input():
    depth = depth_step_scene(32)
    np.testing.assert_array_equal(
        resample.rotate_depth(depth, sphere.yaw_matrix(-2 * math.pi * 5 / 64)),
        np.roll(depth, 5, axis=1),
    )
    with pytest.raises(ValueError, match="float32"):
        resample.rotate_depth(depth.astype(np.uint16), np.eye(3))
    with pytest.raises(ValueError, match="finite"):
        resample.rotate_depth(np.full((32, 64), np.nan, np.float32), np.eye(3))
    with pytest.raises(ValueError, match="one channel"):
        resample.rotate_depth(np.zeros((32, 64, 2), np.float32), np.eye(3))


def test_nearest_for_labels_keeps_label_set():
    rng = np.random.default_rng(6)
    labels = rng.integers(0, 7, (64, 128)).astype(np.uint8)
    out = resample.rotate(labels, random_rotation(rng), interpolation="nearest")
    assert set(np.unique(out)) <= set(range(7))
    # agrees with nearest lookup of the exact formula for most pixels
    rotation = sphere.align_rotation(sphere.pitch_roll_to_vector(10, 80))
    out = resample.rotate(labels, rotation, interpolation="nearest")
    src = sphere.equirect_directions(64, 128) @ rotation
    u, v = sphere.lonlat_to_pixel(*sphere.direction_to_lonlat(src), 128, 64)
    want = labels[np.clip(np.round(v).astype(int), 0, 63), np.round(u).astype(int) % 128]
    assert np.mean(out == want) > 0.97


def test_perspective_pixel_to_direction_frame():
    rotation = sphere.align_rotation(sphere.pitch_roll_to_vector(20, -35)).T @ sphere.yaw_matrix(
        0.7
    )
    w, h = 101, 61
    centre = perspective.perspective_pixel_to_direction(50, 30, rotation, 90.0, w, h)
    np.testing.assert_allclose(centre, rotation @ [1.0, 0.0, 0.0], atol=1e-12)
    # the left and right edges of the image (pixel borders) are fov / 2 either side
    right = perspective.perspective_pixel_to_direction(w - 0.5, 30, rotation, 90.0, w, h)
    left = perspective.perspective_pixel_to_direction(-0.5, 30, rotation, 90.0, w, h)
    assert sphere.angular_error_deg(left, centre) == pytest.approx(45.0)
    assert sphere.angular_error_deg(right, centre) == pytest.approx(45.0)
    assert np.dot(right, rotation @ [0.0, -1.0, 0.0]) > 0.7  # image right is the view's -y
    up = perspective.perspective_pixel_to_direction(50, 0, rotation, 90.0, w, h)
    assert np.dot(up - centre, rotation @ [0.0, 0.0, 1.0]) > 0.5  # row 0 is the view's up
    # a straight image line is a great circle: all its directions share one plane
    u, r = np.linspace(0, 100, 9), np.linspace(3, 55, 9)
    d = perspective.perspective_pixel_to_direction(u, r, rotation, 90.0, w, h)
    normal = np.cross(d[0], d[-1])
    assert np.abs(d @ normal).max() < 1e-12
    with pytest.raises(ValueError, match="fov"):
        perspective.perspective_focal(64, 180.0)


def test_perspective_view_samples_the_panorama():
    height = 128
    d = sphere.equirect_directions(height, 2 * height)
    image = np.round((d + 1.0) * 100.0).astype(np.float32)  # smooth function of the direction
    # the last view looks straight up: samples wrap across the seam and the pole
    rotations = [
        sphere.align_rotation(sphere.pitch_roll_to_vector(-60, 150)),
        sphere.align_rotation([1, 0, 0]),
    ]
    for rotation in (np.eye(3), *rotations):
        view = perspective.perspective_views(image, rotation[None], 100.0, (40, 48))[0]
        cols, rows = np.meshgrid(np.arange(48), np.arange(40))
        d_view = perspective.perspective_pixel_to_direction(cols, rows, rotation, 100.0, 48, 40)
        want = (d_view + 1.0) * 100.0
        assert view.shape == (40, 48, 3) and view.dtype == np.float32
        assert np.abs(view - want).max() < 2.0  # bilinear over ~1.4 degree pixels


def test_the_fast_map_of_a_view_is_the_exact_one_within_a_twentieth_of_a_pixel():
    """``fast_perspective_map`` (float32, OpenCV's phase) against ``perspective_map``
    (float64), for views looking anywhere, a pole and the seam included."""
    in_hw = (512, 1024)
    rotations = [
        sphere.align_rotation(sphere.pitch_roll_to_vector(p, r)).T
        for p, r in ((0, 0), (35, -120), (-80, 40), (89, 179))
    ]
    for rotation in rotations:
        exact = perspective.perspective_map(rotation, 90.0, (64, 64), in_hw, pad=1)
        fast = perspective.fast_perspective_map(rotation, 90.0, (64, 64), in_hw, pad=1)
        du = np.abs(exact[0] - fast[0])
        du = np.minimum(du, in_hw[1] - du)  # the seam: a whole turn apart is the same place
        assert du.max() < 0.05 and np.abs(exact[1] - fast[1]).max() < 0.05


def test_threads_change_the_threads_not_the_result():
    image = np.random.default_rng(5).integers(0, 256, (512, 1024, 3), dtype=np.uint8)
    depth = (1.0 + image[..., 0]).astype(np.float32)
    turn = sphere.align_rotation(sphere.pitch_roll_to_vector(30.0, -50.0))
    alone = resample.rotate(image, turn)
    depth_alone = resample.rotate_depth(depth, turn)
    for threads in (2, 3, 0):
        np.testing.assert_array_equal(resample.rotate(image, turn, threads=threads), alone)
        np.testing.assert_array_equal(
            resample.rotate_depth(depth, turn, threads=threads), depth_alone
        )
    assert resample.resolve_threads(0) == min(os.cpu_count() or 1, 8)
    with pytest.raises(ValueError, match="threads"):
        resample.rotate(image, turn, threads=-1)
