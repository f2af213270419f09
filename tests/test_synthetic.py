"""The synthetic RGB-D generator: closed-form depth, conventions, determinism, files."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from service.cli.main import main
from service.geometry import resample, sphere
from service.io import codecs
from service.synthetic import generate, raycast, tilt
from service.synthetic.scene import Prism, Scene, Sphere

ROOM = [[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]]
CAMERA = [1.0, 2.0, 1.5]
CEILING = 2.5


def box_room(prisms=(), spheres=(), room=ROOM, camera=CAMERA) -> Scene:
    return Scene(
        kind="indoor", seed=0, camera=list(camera), room=[list(p) for p in room],
        ceiling=CEILING, room_shape="box", prisms=list(prisms), spheres=list(spheres),
        wall_materials=[0] * len(room),
    )  # fmt: skip


def depth_towards(scene: Scene, direction) -> float:
    """Depth of the single ray along ``direction`` (need not be unit length)."""
    lon, lat = sphere.direction_to_lonlat(np.asarray(direction, float))
    return float(raycast.cast_grid(scene, np.array([lon]), np.array([lat])).depth[0, 0])


def slab_distance(origin: np.ndarray, d: np.ndarray, lo, hi) -> np.ndarray:
    """Closed form: distance along unit rays ``d`` (..., 3) from inside a box to its walls."""
    with np.errstate(divide="ignore"):
        t = np.where(d > 0, (np.asarray(hi) - origin) / d, (np.asarray(lo) - origin) / d)
    return np.min(np.where(t > 0, t, np.inf), axis=-1)


# ------------------------------------------------------------------ exact depth


@pytest.mark.parametrize(
    ("direction", "expected"),
    [
        ((1.0, 0.0, 0.0), 3.0),  # straight at the wall x = 4
        ((0.0, 1.0, 0.0), 1.0),  # the wall y = 3 (y is the viewer's left)
        ((-1.0, 0.0, 0.0), 1.0),  # the wall x = 0
        ((0.0, 0.0, -1.0 + 1e-12), 1.5),  # almost straight down at the floor
        ((0.1, -0.05, -1.0), 1.5 * math.sqrt(1 + 0.1**2 + 0.05**2)),  # floor, oblique
        ((0.2, 0.1, 1.0), 1.0 * math.sqrt(1 + 0.2**2 + 0.1**2)),  # ceiling, oblique
        ((3.0, 1.0, 1.0), math.sqrt(11.0)),  # diagonal into the corner (4, 3, 2.5)
        ((-1.0, -2.0, -1.5), math.sqrt(1 + 4 + 2.25)),  # into the floor corner (0, 0, 0)
    ],
)
def test_box_room_depth_is_the_closed_form_distance(direction, expected):
    assert depth_towards(box_room(), direction) == pytest.approx(expected, abs=1e-4)


def test_box_room_whole_panorama_matches_slab_distances():
    hits = raycast.cast(box_room(), 64)
    d = sphere.equirect_directions(64, 128)
    expected = slab_distance(np.array(CAMERA), d, (0, 0, 0), (4, 3, CEILING))
    assert hits.depth.dtype == np.float32
    assert np.abs(hits.depth - expected).max() < 1e-4
    # distance along the ray, not z-depth or horizontal distance
    assert hits.depth[-1, 0] == pytest.approx(1.5 / abs(d[-1, 0, 2]), abs=1e-4)


def test_ray_directions_are_the_rotation_cores():
    hits = raycast.cast(box_room(), 16)
    dx, dy, dz = hits.directions()
    got = np.stack(np.broadcast_arrays(dx, dy, dz), axis=-1)
    assert np.abs(got - sphere.equirect_directions(16, 32)).max() < 1e-6


def test_known_box_cylinder_and_sphere():
    box = Prism([[2.0, -0.5], [3.0, -0.5], [3.0, 0.5], [2.0, 0.5]], 0.0, 1.0, 0, 0)
    cylinder = Prism([], 0.0, 2.0, 0, 0, center=[0.0, -3.0], radius=0.5)
    stool = Prism([], 0.0, 1.0, 0, 0, center=[0.0, 3.0], radius=0.5)
    ball = Sphere([-3.0, 0.0, 1.5], 0.5, 0)
    room = [[-5.0, -5.0], [5.0, -5.0], [5.0, 5.0], [-5.0, 5.0]]
    scene = box_room([box, cylinder, stool], [ball], room=room, camera=[0.0, 0.0, 1.5])
    # the top face at (2.5, 0, 1): the ray passes above the side x = 2 (z = 1.1 there)
    assert depth_towards(scene, (2.5, 0.0, -0.5)) == pytest.approx(math.sqrt(6.5), abs=1e-4)
    # the side face x = 2 at (2, 0.2, 0.5)
    assert depth_towards(scene, (2.0, 0.2, -1.0)) == pytest.approx(math.sqrt(5.04), abs=1e-4)
    # above the box: the far wall x = 5 at height 1.5 + 5 * 0.05
    assert depth_towards(scene, (1.0, 0.0, 0.05)) == pytest.approx(5 * math.hypot(1, 0.05), 1e-6)
    # the cylinder, head-on and off-centre (horizontal rays)
    assert depth_towards(scene, (0.0, -1.0, 0.0)) == pytest.approx(2.5, abs=1e-4)
    a = 0.1
    expected = 3 * math.cos(a) - math.sqrt(0.25 - (3 * math.sin(a)) ** 2)
    assert depth_towards(scene, (math.sin(a), -math.cos(a), 0.0)) == pytest.approx(expected, 1e-5)
    # towards the tall cylinder's top centre the side is hit first, at y = -2.5
    side = math.hypot(2.5, 0.5 * 2.5 / 3)
    assert depth_towards(scene, (0.0, -3.0, 0.5)) == pytest.approx(side, abs=1e-4)
    # the short cylinder's top cap at (0, 3, 1): the ray passes above its near side
    assert depth_towards(scene, (0.0, 3.0, -0.5)) == pytest.approx(math.sqrt(9.25), abs=1e-4)
    # the sphere, head-on, and a ray that misses it (the wall x = -5)
    assert depth_towards(scene, (-1.0, 0.0, 0.0)) == pytest.approx(2.5, abs=1e-4)
    assert depth_towards(scene, (-1.0, 0.3, 0.0)) == pytest.approx(5 * math.hypot(1, 0.3), 1e-5)


# ------------------------------------------------------------------ generated scenes


def test_same_seed_same_arrays_different_seed_differs():
    a, b, c = generate(7, 32), generate(7, 32), generate(8, 32)
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth)
    assert a.params == b.params
    assert not np.array_equal(a.depth, c.depth) and not np.array_equal(a.rgb, c.rgb)


@pytest.mark.parametrize("kind", ["indoor", "outdoor"])
def test_depth_agrees_across_resolutions(kind):
    # pixel (r, u) of H = 32 and pixel (3r + 1, 3u + 1) of H = 96 share one direction
    small, large = generate(11, 32, kind), generate(11, 96, kind)
    assert small.rgb.shape == (32, 64, 3) and large.depth.shape == (96, 192)
    shared = large.depth[1::3, 1::3]
    close = np.isclose(small.depth, shared, rtol=1e-5, atol=1e-5)
    assert close.mean() > 0.995  # only rays grazing an edge may differ by rounding


def test_depth_valid_indoors_and_sky_only_invalid_outdoors():
    for seed in range(3):
        indoor = generate(seed, 32, "indoor")
        assert np.isfinite(indoor.depth).all() and indoor.depth.min() > 0
        assert indoor.rgb.dtype == np.uint8 and indoor.rgb.shape == (32, 64, 3)
    outdoor = generate(3, 32, "outdoor")
    depth = outdoor.depth
    assert np.isfinite(depth).all() and depth.min() >= 0
    assert (depth[16:] > 0).all()  # the ground is below every pixel under the horizon
    assert (depth[:16] == 0).mean() > 0.3  # the sky is invalid ...
    hits = raycast.cast(outdoor.scene, 32)
    assert np.array_equal(depth == 0, hits.surface == hits.surfaces.sky)  # ... and only it


def test_floor_below_the_horizon_and_ceiling_above():
    scene = generate(5, 64).scene
    hits = raycast.cast(scene, 64)
    group = raycast.attributes(hits)["group"]
    rows = np.arange(64)[:, None] * np.ones((1, 128), int)
    assert (group == raycast.FLOOR).any() and (group == raycast.CEILING).any()
    assert rows[group == raycast.FLOOR].min() >= 32
    assert rows[group == raycast.CEILING].max() < 32
    _, _, z = hits.points()
    assert np.abs(z[group == raycast.FLOOR]).max() < 1e-4
    assert np.abs(z[group == raycast.CEILING] - scene.ceiling).max() < 1e-4


def test_up_vector_and_tilt_through_the_rotation_core():
    upright = generate(2, 48)
    assert np.array_equal(upright.up, [0.0, 0.0, 1.0])
    v = sphere.pitch_roll_to_vector(25.0, -15.0)
    tilted = tilt(upright, v)
    q = sphere.align_rotation(v)
    assert np.allclose(tilted.up, v)
    assert np.array_equal(tilted.rgb, resample.rotate(upright.rgb, q.T))
    assert np.array_equal(tilted.depth, resample.rotate_depth(upright.depth, q.T))
    # physically: the tilted pixel in direction d sees the scene along Q(v) d
    d = sphere.equirect_directions(48, 96)
    rng = np.random.default_rng(0)
    errors = []
    for r, u in zip(rng.integers(4, 44, 40), rng.integers(0, 96, 40), strict=True):
        errors.append(abs(depth_towards(upright.scene, q @ d[r, u]) / tilted.depth[r, u] - 1))
    assert np.median(errors) < 0.02
    # a tilted scene's up vector, aligned back, is upright again
    assert np.allclose(q @ v, [0.0, 0.0, 1.0])


# ------------------------------------------------------------------ command line


def test_cli_writes_png_exr_json_per_scene(tmp_path, capsys):
    out = tmp_path / "synth"
    assert main(["synth", "--out", str(out), "--count", "2", "--seed", "5", "--size", "64x32"]) == 0
    for i, seed in enumerate((5, 6)):
        rgb = codecs.read_image(out / f"{i:05d}.png")
        depth = codecs.read_depth_exr(out / f"{i:05d}.exr")
        meta = json.loads((out / f"{i:05d}.json").read_text())
        assert rgb.shape == (32, 64, 3) and depth.shape == (32, 64)
        assert meta["seed"] == seed and meta["up"] == [0.0, 0.0, 1.0]
        assert meta["params"]["camera"] and meta["params"]["kind"] == "indoor"
        assert np.array_equal(depth, generate(seed, 32).depth)
    assert "wrote 2 scenes" in capsys.readouterr().out


def test_cli_rejects_a_non_equirectangular_size(tmp_path):
    with pytest.raises(SystemExit):
        main(["synth", "--out", str(tmp_path), "--size", "100x100"])


def test_scene_without_lights_renders():
    """Seed 1020 has no lamps but glossy floors: the lamp colour must stay a 3-vector."""
    scene = generate(1020, height=64, kind="indoor")
    assert scene.rgb.shape == (64, 128, 3) and np.isfinite(scene.depth).all()
