"""eval-upright: statistics match hand-computed values; the command writes its figures."""

from __future__ import annotations

import json

import numpy as np
import pytest

from service.evaluation import upright as eval_upright
from service.geometry import sphere
from service.inference.calibration import KINDS
from service.io import codecs


def test_summary_statistics_by_hand():
    errors = np.array([0.5, 1.5, 3.0, 10.0, 100.0, 4.0])
    vectors = np.tile([0.0, 0.0, 1.0], (6, 1))
    s = eval_upright.summarise(errors, vectors)
    assert s["under_1"] == pytest.approx(1 / 6)
    assert s["under_2"] == pytest.approx(2 / 6)
    assert s["under_5"] == pytest.approx(4 / 6)
    assert s["under_12"] == pytest.approx(5 / 6)
    assert s["inverted"] == pytest.approx(1 / 6)
    assert s["median_deg"] == pytest.approx(3.5)
    # all six sit in the pitch 0 / roll 0 cell: its median is the overall median
    assert s["max_cell_median_deg"] == pytest.approx(3.5)


def test_cell_medians_place_samples_by_pitch_and_roll():
    pitch_roll = np.array([[-80.0, -170.0]] * 3 + [[40.0, 100.0]] * 3 + [[0.0, 0.0]] * 2)
    errors = np.array([1.0, 2.0, 3.0, 7.0, 8.0, 9.0, 50.0, 60.0])
    grid = eval_upright.cell_medians(errors, pitch_roll)
    assert grid[0, 0] == 2.0
    row = np.digitize(40.0, eval_upright.PITCH_EDGES) - 1
    col = np.digitize(100.0, eval_upright.ROLL_EDGES) - 1
    assert grid[row, col] == 8.0
    assert np.isnan(grid[6, 12])  # two samples only: not enough for a cell
    assert np.sum(~np.isnan(grid)) == 2


@pytest.mark.slow
def test_eval_upright_command_end_to_end(tmp_path):
    """A real exported model on real files: the figures and the JSON come out consistent."""
    import torch

    from service.cli.main import main
    from training.export import export_upright
    from training.upright_model import UprightNet

    torch.manual_seed(0)
    models = tmp_path / "models"
    export_upright(
        UprightNet("vector"), models / "upright.onnx", (160, 320), {"samples": 0, "best": 0}
    )
    images = tmp_path / "images"
    images.mkdir()
    d = sphere.equirect_directions(128, 256)
    for k in range(2):
        sky = (0.5 + 0.5 * d[..., 2:3] * [1.0, 0.8 - 0.3 * k, 0.3]) * 255
        codecs.write_image(images / f"p{k}.png", sky.astype(np.uint8))
    out = tmp_path / "out"
    code = main(
        [
            "eval-upright",
            "--images",
            str(images),
            "--poses",
            "3",
            "--models",
            str(models),
            "--variants",
            "vectorup",
            "vectorup-tta",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    results = json.loads((out / "upright_results.json").read_text())
    assert set(results) == {"VectorUp", "VectorUp + TTA"}
    assert results["VectorUp"]["count"] == 6
    assert results["VectorUp"]["max_cell_median_deg"] is None  # 6 poses: no cell has 3
    for name in ("upright_percentiles.png", "upright_cells.png"):
        assert codecs.read_image(out / name).shape[2] == 3


def test_by_kind_and_made_worse_shares():
    errors = np.array([1.0, 2.0, 10.0, 3.0])
    vectors = np.tile([0.0, 0.0, 1.0], (4, 1))
    kinds = np.array(["indoor", "indoor", "outdoor", "indoor"])
    cnn = np.array([1.0, 5.0, 4.0, 0.5])  # sample 3 got 6 deg worse, sample 4 2.5 deg worse
    images = np.array(["a.jpg", "b.jpg", "b.jpg", "b.jpg"])
    s = eval_upright.summarise(errors, vectors, kinds, cnn, images)
    assert s["by_kind"]["indoor"] == {"count": 3, "under_5": 1.0, "median_deg": 2.0}
    assert s["by_kind"]["outdoor"]["under_5"] == 0.0
    assert s["by_image"]["b.jpg"] == {
        "count": 3,
        "under_5": pytest.approx(2 / 3),
        "median_deg": 3.0,
    }
    assert s["worse_by_2deg"] == pytest.approx(0.5)
    table = eval_upright.format_table({"X": {**s, "max_cell_median_deg": None}})
    assert "  a.jpg" in table and "66.7%" in table.splitlines()[-1]


def test_the_confidence_bands_are_those_of_the_calibrated_confidence_the_service_serves(tmp_path):
    """A calibration table beside the models is applied as the service applies it: with a
    table that maps every raw score to one value, every answer lands in that value's band."""
    from service.cli.main import main
    from service.synthetic import generate
    from tests.conftest import MODELS

    images = tmp_path / "images"
    images.mkdir()
    codecs.write_image(images / "room.png", generate(7, height=128, kind="indoor").rgb)
    bands_by_value = {}
    for value in (0.2, 0.97):
        models = tmp_path / f"models-{value}"
        models.mkdir()
        for path in MODELS.glob("upright*"):
            (models / path.name).symlink_to(path)
        table = {"scores": [0.0, 1.0], "values": [value, value], "count": 2}
        (models / "confidence.json").write_text(json.dumps(dict.fromkeys(KINDS, table)))
        out = tmp_path / f"out-{value}"
        args = ["eval-upright", "--images", str(images), "--poses", "2", "--models", str(models)]
        assert main([*args, "--variants", "int8-tta-refine", "--out", str(out)]) == 0
        (result,) = json.loads((out / "upright_results.json").read_text()).values()
        bands_by_value[value] = {
            (b["low"], b["high"]): b["count"] for b in result["confidence"]["bands"] if b["count"]
        }
    assert bands_by_value[0.2] == {(0.0, 0.5): 2}
    assert bands_by_value[0.97] == {(0.95, 0.99): 2}


def test_sideways_upside_down_rotated_and_abstained_shares_by_hand():
    errors = np.array([1.0, 70.0, 90.0, 119.0, 130.0, 3.0, 59.0, 170.0])
    vectors = np.tile([0.0, 0.0, 1.0], (8, 1))
    rotated = np.array([0, 1, 1, 0, 0, 0, 0, 0], bool)
    abstained = np.array([0, 0, 0, 1, 1, 0, 1, 0], bool)
    s = eval_upright.summarise(errors, vectors, rotated=rotated, abstained=abstained)
    assert s["sideways"] == pytest.approx(3 / 8)  # 70, 90, 119 (60-120)
    assert s["upside_down"] == pytest.approx(2 / 8)  # 130, 170
    assert s["inverted"] == pytest.approx(3 / 8)  # over 90: 119, 130, 170
    assert s["rotated"] == pytest.approx(2 / 8) and s["abstained"] == pytest.approx(3 / 8)


def test_the_protocols_poses():
    from service.evaluation import poses

    hand = poses.protocol_poses("handheld", 50, 8, 3)
    tilts = np.degrees(np.arccos(hand[..., 2]))
    assert hand.shape == (8, 50, 3) and tilts.min() >= 3.0 and tilts.max() <= 30.0
    assert np.ptp(np.arctan2(hand[..., 1], hand[..., 0])) > 5.0  # any azimuth
    np.testing.assert_allclose(np.linalg.norm(hand, axis=-1), 1.0)
    level = poses.protocol_poses("level", 4, 2, 3)
    assert np.array_equal(level, np.broadcast_to(sphere.UP, (2, 4, 3)))
    sphere_poses = poses.protocol_poses("sphere", 4, 2, 3)
    assert (np.degrees(np.arccos(sphere_poses[..., 2])) > 90).any()
    image = np.arange(8 * 16 * 3, dtype=np.uint8).reshape(8, 16, 3)
    views = [poses.level_view(image, np.random.default_rng(s)) for s in range(12)]
    for view in views:  # a whole-column turn, perhaps mirrored: every row keeps its pixels
        assert view.shape == image.shape
        assert all(sorted(map(tuple, view[r])) == sorted(map(tuple, image[r])) for r in range(8))
    assert len({v.tobytes() for v in views}) > 6


def test_figures_by_source_type_and_kind_by_hand():
    errors = np.array([1.0, 150.0, 3.0, 80.0, 2.0, 20.0])
    vectors = np.tile([0.0, 0.0, 1.0], (6, 1))
    sources = np.array(["camera", "camera", "camera", "hdri", "hdri", "render"])
    kinds = np.array(["indoor", "indoor", "outdoor", "outdoor", "outdoor", "indoor"])
    confidence = np.array([0.99, 0.97, np.nan, 0.96, 0.5, 0.95])
    flagged = np.array([0, 1, 0, 0, 0, 0], bool)
    none = np.zeros(6, bool)
    s = eval_upright.summarise(
        errors, vectors, kinds, None, None, confidence, flagged, none, none, sources
    )
    camera, indoor = s["by_source"]["camera"], s["by_source"]["camera indoor"]
    assert camera["count"] == 3 and camera["under_5"] == pytest.approx(2 / 3)
    assert camera["upside_down"] == pytest.approx(1 / 3)
    assert camera["wrong_axis_unflagged"] == 0.0  # the one upside down is flagged
    assert camera["threshold_under_5"] == pytest.approx(0.5)  # 0.99 right, 0.97 wrong
    assert camera["threshold_reach"] == pytest.approx(2 / 3)  # NaN counts as unreached
    assert indoor["count"] == 2 and s["by_source"]["camera outdoor"]["count"] == 1
    hdri = s["by_source"]["hdri"]
    assert hdri["sideways"] == 0.5 and hdri["wrong_axis_unflagged"] == 0.5
    assert s["by_source"]["render"]["threshold_under_5"] == 0.0
    table = eval_upright.format_table({"X": {**s, "max_cell_median_deg": None}})
    assert "X | camera indoor: n 2" in table
