"""The views' opinion: cube faces of a frame, their labels and the evidence they give."""

from __future__ import annotations

import numpy as np
import pytest

from service.evaluation import poses
from service.geometry import perspective, sphere
from service.inference import views
from service.inference.axis import AXES, DOWN_AXIS, UP_AXIS, AxisClassifier
from service.pipeline.orientation import PRIORS
from service.pipeline.upright import SecondOpinion, choose_axis
from service.synthetic import generate
from tests.conftest import MODELS


def random_frame(rng: np.random.Generator) -> np.ndarray:
    """A random rotation (rows: the frame's axes in the panorama's frame)."""
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_each_face_looks_along_its_frame_axis_with_the_sides_upright():
    rng = np.random.default_rng(1)
    frame = random_frame(rng)
    rotations = views.face_rotations(frame)
    axes_in_panorama = frame.T @ AXES.T  # column j: frame axis j in the panorama's frame
    for face, rotation in enumerate(rotations):
        centre = perspective.perspective_pixel_to_direction(15.5, 15.5, rotation, 90.0, 32, 32)
        assert np.allclose(centre, axes_in_panorama[:, face], atol=1e-9)
        top = perspective.perspective_pixel_to_direction(15.5, 0.0, rotation, 90.0, 32, 32)
        if face < 4:  # the sides: the top of the view leans towards the frame's +z
            assert top @ axes_in_panorama[:, 4] > 0.6


@pytest.mark.parametrize("axis", range(6))
def test_the_faces_labels_move_onto_the_frame_axis_the_up_lies_on(axis):
    """A face's class (the camera axis nearest the up) lands, through ``FACE_PERMS``, on the
    frame axis that the up lies on: the link between the training labels and the evidence."""
    rng = np.random.default_rng(axis)
    frame = random_frame(rng)
    up = frame.T @ AXES[axis]
    up = sphere.axis_angle_matrix(rng.normal(size=3), np.radians(10.0)) @ up  # jittered
    labels = np.argmax(views.view_labels(frame, up) @ AXES.T, axis=1)
    assert [views.FACE_PERMS[face][k] for face, k in enumerate(labels)] == [axis] * 6
    assert labels[axis] == 0  # the face looking along the up looks up (+x)


def test_a_view_shows_what_its_label_says():
    """Sky above, ground below, tilted to a known up: in every face, the bright side is where
    its label puts the up (the top row for +z, the left column for +y, all of it for +x)."""
    height, width = 256, 512
    lat = sphere.latitudes(height)
    upright = np.where(lat[:, None, None] > 0, 230, 20).astype(np.uint8)
    upright = np.broadcast_to(upright, (height, width, 3)).copy()
    rng = np.random.default_rng(7)
    for _ in range(4):
        v = sphere.as_unit_vector(rng.normal(size=3))
        tilted = views.working_image(poses.tilt(upright, v))
        frame = random_frame(rng)
        frame = nearest_axis_frame(frame, v)
        faces = views.frame_views(tilted, frame, 90.0, 64).astype(float).mean(axis=3)
        labels = np.argmax(views.view_labels(frame, v) @ AXES.T, axis=1)
        for view, label in zip(faces, labels, strict=True):
            top, bottom = view[:8].mean(), view[-8:].mean()
            left, right = view[:, :8].mean(), view[:, -8:].mean()
            expected = {
                0: view.mean() > 150,
                1: view.mean() < 100,
                2: left > right + 50,
                3: right > left + 50,
                4: top > bottom + 50,
                5: bottom > top + 50,
            }
            assert expected[int(label)], (label, top, bottom, left, right)


def nearest_axis_frame(frame: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``frame`` turned by the smallest rotation that puts its axis nearest ``v`` within 5
    degrees of ``v`` (a frame from lines, a little off)."""
    axis = int(np.argmax(AXES @ (frame @ v)))
    target = frame.T @ AXES[axis]
    turn = sphere.align_rotation(v).T @ sphere.align_rotation(target)  # target -> v
    jitter = sphere.axis_angle_matrix(np.cross(v, [0.3, 0.1, 0.9]), np.radians(4.0))
    return frame @ (jitter @ turn).T


@pytest.fixture(scope="module")
def judge() -> views.ViewJudge:
    return views.ViewJudge.from_models_dir(MODELS)


def room(seed: int, v: np.ndarray) -> np.ndarray:
    return poses.tilt(generate(seed, height=512, kind="indoor").rgb, v)


def test_the_views_find_the_up_of_rooms_they_never_saw(judge):
    """Tilted synthetic rooms (seeds no model trained on), each frame a random turn of the
    world's with the up on a random axis: the views' evidence names that axis, by a margin."""
    rng = np.random.default_rng(11)
    margins = []
    for k in range(6):
        v = sphere.as_unit_vector(rng.normal(size=3))
        frame = nearest_axis_frame(random_frame(rng), v)
        truth = int(np.argmax(AXES @ (frame @ v)))
        evidence = judge.judge(views.working_image(room(5_000_000 + k, v)), frame)
        others = np.delete(evidence.log_evidence, truth)
        margins.append(evidence.log_evidence[truth] - others.max())
    assert min(margins) > 2.0, margins


def test_two_opinions_that_see_different_things_are_a_dispute(judge):
    """AxisUp shown the room upside down while the views see it as it is: the choice says
    the two disagree, and the answer built on it abstains under ``upright``."""
    axis_model = AxisClassifier.from_models_dir(MODELS)
    level = generate(5_000_100, height=512, kind="indoor").rgb
    flipped = poses.tilt(level, -sphere.UP)
    opinion = SecondOpinion(judge, views.working_image(level))
    _, choice, _ = choose_axis(
        axis_model.model_input(flipped), [sphere.UP], axis_model, opinion=opinion
    )
    assert choice.axis_up.axis == DOWN_AXIS and choice.views.axis == UP_AXIS
    assert choice.disputed
    _, agreed, _ = choose_axis(
        axis_model.model_input(level), [sphere.UP], axis_model, opinion=opinion
    )
    assert not agreed.disputed and agreed.axis == UP_AXIS


@pytest.mark.parametrize("axis", range(6))
def test_the_first_faces_are_two_sides_of_the_axis_at_right_angles(axis):
    first = views.first_faces(axis)
    directions = AXES[list(first)]
    assert np.allclose(directions @ AXES[axis], 0.0)  # both perpendicular to the axis
    assert directions[0] @ directions[1] == 0.0  # and to each other


def test_the_first_two_faces_answer_alone_only_for_the_axis_they_confirm(judge):
    """Two side faces of the true axis answer alone where they confirm it (the other four are
    not cut), on most clear rooms; asked about a wrong axis, they never confirm it, and all
    six faces are judged."""
    v = sphere.pitch_roll_to_vector(12.0, -7.0)
    frame = nearest_axis_frame(random_frame(np.random.default_rng(3)), v)
    truth = int(np.argmax(AXES @ (frame @ v)))
    prior, alone = PRIORS["any"], 0
    for seed in range(5_000_200, 5_000_204):
        opinion = SecondOpinion(judge, views.working_image(room(seed, v)))
        right, _ = opinion.weighed(frame, prior, truth, None)
        assert right.axis == truth
        alone += right.faces == views.first_faces(truth)
        wrong, _ = opinion.weighed(frame, prior, truth ^ 1, None)  # the room upside down
        assert sorted(wrong.faces) == list(views.ALL_FACES) and wrong.axis == truth
    assert alone >= 2
