"""Capture conditions, and the service under them: no answer inverted without the flag."""

from __future__ import annotations

import numpy as np
import pytest

from service.evaluation import conditions
from service.geometry import resample, sphere
from service.pipeline.engine import Engine
from service.synthetic import generate
from tests.conftest import MODELS


def upright_scene() -> np.ndarray:
    return generate(41, height=128, kind="indoor").rgb


POLE_CONDITIONS = [
    name for name in conditions.SCENE_CONDITIONS if name not in ("dark", "glossy", "dark-ceiling")
]


@pytest.mark.parametrize("name", POLE_CONDITIONS)
def test_scene_conditions_act_around_the_world_poles(name):
    image = upright_scene()
    out = conditions.captured(image, sphere.UP, name, np.random.default_rng(1))
    assert out.shape == image.shape and out.dtype == np.uint8
    changed = np.any(out != image, axis=2)
    rows = changed.mean(axis=1)
    middle = rows[len(rows) // 2 - 8 : len(rows) // 2 + 8]
    assert middle.max() == 0, name  # caps, bands, tripods, logos, shadows leave the horizon
    top, bottom = rows[:10].mean(), rows[-10:].mean()
    if name.startswith("zenith"):
        assert top > 0.5 and bottom == 0
    elif name.startswith(("nadir", "tripod", "logo", "shadow")):
        assert bottom > 0.2 and top == 0
    else:
        assert top > 0.5 and bottom > 0.5


def test_a_dark_capture_is_darker():
    image = upright_scene()
    out = conditions.captured(image, sphere.UP, "dark", np.random.default_rng(1))
    assert out.mean() < 0.6 * image.mean()


def test_a_glossy_floor_mirrors_the_ceiling_and_leaves_it_alone():
    """The lower hemisphere follows the upper one mirrored about the horizon (its rows
    correlate with the rows above, taken in reverse, more than with themselves before)."""
    image = upright_scene()
    out = conditions.captured(image, sphere.UP, "glossy", np.random.default_rng(2))
    half = image.shape[0] // 2
    assert np.array_equal(out[:half], image[:half])
    floor = out[half:].mean(axis=2).ravel()
    mirrored = image[:half][::-1].mean(axis=2).ravel()
    before = image[half:].mean(axis=2).ravel()
    assert np.corrcoef(floor, mirrored)[0, 1] > np.corrcoef(floor, before)[0, 1]
    assert out[half:].mean() < image[:half].mean()  # a dark floor


def test_a_dark_ceiling_over_a_bright_floor():
    image = np.full((64, 128, 3), 120, np.uint8)
    out = conditions.captured(image, sphere.UP, "dark-ceiling", np.random.default_rng(3))
    assert out[0].mean() < 0.65 * 120 and out[-1].mean() > 1.15 * 120
    assert abs(out[31:33].astype(float).mean() - 120) < 2  # the horizon as it was


def test_a_nadir_logo_is_a_disc_with_writing():
    """Around the nadir a flat colour with text of the complementary colour: two colours
    dominate the disc, and the disc is round (its rows' angular radius is one)."""
    image = np.full((256, 512, 3), 128, np.uint8)
    out = conditions.captured(image, sphere.UP, "logo", np.random.default_rng(4))
    d = sphere.equirect_directions(256, 512)
    changed = np.any(out != 128, axis=2)
    angle = np.degrees(np.arccos(np.clip(-d[..., 2], -1, 1)))
    assert changed.any() and 8.0 - 1.5 <= angle[changed].max() <= 20.0 + 1.5
    disc = angle < angle[changed].max() * 0.8
    colours, counts = np.unique(out[disc].reshape(-1, 3), axis=0, return_counts=True)
    top = colours[np.argsort(counts)[-2:]]
    assert np.abs(top[0].astype(int) + top[1] - 255).max() <= 2  # colour and its complement


def test_a_scene_and_a_capture_condition_combine():
    image = upright_scene()
    v = sphere.pitch_roll_to_vector(10.0, 5.0)
    rng = np.random.default_rng
    combined = conditions.captured(image, v, "tripod+jpeg", rng(0))
    assert combined.shape == image.shape
    assert conditions.split_condition("tripod+camera") == ("tripod", "camera")
    assert conditions.split_condition("none") == (None, None)
    for bad in ("camera+tripod", "tripod+dark", "jpeg+camera", "tripod+"):
        with pytest.raises(ValueError, match="condition"):
            conditions.captured(image, v, bad, rng(0))


def test_a_cap_is_tilted_with_the_scene():
    """A black nadir cap lands around -v in the tilted capture (where the world's down is)."""
    image = np.full((128, 256, 3), 200, np.uint8)
    v = sphere.pitch_roll_to_vector(50.0, 20.0)
    out = conditions.captured(image, v, "nadir-black", np.random.default_rng(2))
    d = sphere.equirect_directions(128, 256)
    black = out.max(axis=2) < 30
    assert black.any()
    assert (d[black] @ -v).min() > np.cos(np.radians(41.0))  # within the largest radius of -v


def test_capture_conditions_act_after_the_tilt():
    image = upright_scene()
    v = sphere.pitch_roll_to_vector(30.0, 0.0)
    tilted = resample.rotate(image, sphere.align_rotation(v).T)
    small = conditions.captured(image, v, "small", np.random.default_rng(0))
    assert small.shape == (*conditions.SMALL_HW, 3)
    jpeg = conditions.captured(image, v, "jpeg", np.random.default_rng(0))
    assert jpeg.shape == tilted.shape and 0 < np.abs(jpeg.astype(int) - tilted).mean() < 20
    with pytest.raises(ValueError, match="condition"):
        conditions.captured(image, v, "fog", np.random.default_rng(0))


@pytest.mark.slow
def test_capped_and_dark_rooms_are_never_inverted_without_the_flag():
    engine = Engine.load(MODELS, with_depth=False)
    rng = np.random.default_rng(5)
    names = ["nadir-black", "zenith-black", "both-grey", "nadir-blur", "tripod", "dark"]
    wrong = []
    for k in range(24):
        scene = generate(3000 + k, height=256, kind="indoor" if k % 3 else "outdoor").rgb
        v = sphere.fibonacci_upright_vectors(24)[k]  # every tilt, upside down included
        name = names[k % len(names)]
        captured = conditions.captured(scene, v, name, rng)
        result = engine.estimate_upright(captured)
        if sphere.angular_error_deg(result.vector, v) > 90 and not result.flipped_suspect:
            wrong.append((k, name))
    engine.close()
    assert not wrong, wrong


def test_the_camera_rendering_changes_colours_not_geometry():
    """A camera's rendering is seeded, keeps the size, changes the colours and keeps the
    image's structure where it is (the edges of the room stay put)."""
    image = upright_scene()
    a = conditions.captured(image, sphere.UP, "camera", np.random.default_rng(3))
    b = conditions.captured(image, sphere.UP, "camera", np.random.default_rng(3))
    c = conditions.captured(image, sphere.UP, "camera", np.random.default_rng(4))
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert a.shape == image.shape and a.dtype == np.uint8
    assert np.abs(a.astype(int) - image).mean() > 2
    grey_in, grey_out = image.mean(axis=2), a.mean(axis=2)
    middle = slice(32, 96)  # away from the nadir logo
    corr = np.corrcoef(grey_in[middle].ravel(), grey_out[middle].ravel())[0, 1]
    assert corr > 0.8
