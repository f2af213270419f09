"""Wedge mixes: upright scenes made of several sources, and tilted copies labelled right."""

from __future__ import annotations

import numpy as np

from service import rotation
from training.upright_data import wedge_mix, wedge_mix_batches


def _capped_uprights(count: int, hw: tuple[int, int]) -> list[np.ndarray]:
    """Upright sources: a white cap above 60 deg elevation, below it one grey level each."""
    lat = np.degrees(np.arcsin(rotation.equirect_directions(*hw)[..., 2]))
    images = []
    for k in range(count):
        image = np.full((*hw, 3), 20 + 30 * k, dtype=np.uint8)
        image[lat > 60] = 255
        images.append(image)
    return images


def test_a_wedge_mix_takes_whole_columns_of_two_or_three_sources():
    uprights = _capped_uprights(5, (32, 64))
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(40):
        mix = wedge_mix(uprights, rng)
        assert mix.shape == uprights[0].shape
        bottom_row = mix[-1, :, 0]
        levels = set(bottom_row.tolist())
        assert len(levels) in (2, 3)
        seen.add(len(levels))
        # every column is one source's column, and each source's columns are one wedge
        assert np.all(mix[mix.shape[0] // 2 :, :, 0] == bottom_row)
        assert np.count_nonzero(bottom_row != np.roll(bottom_row, 1)) == len(levels)
        assert np.all(mix[0] == 255)  # the caps stay where they were: the mix is upright
    assert seen == {2, 3}


def test_wedge_mix_batches_put_the_cap_at_the_label():
    """The white cap's centre in each tilted sample points along the sample's up vector."""
    hw = (48, 96)
    uprights = _capped_uprights(4, (2 * hw[0], 2 * hw[1]))
    images, vectors = next(wedge_mix_batches(uprights, 6, hw, np.random.default_rng(1)))
    assert images.shape == (6, *hw, 3) and images.dtype == np.uint8
    np.testing.assert_allclose(np.linalg.norm(vectors, axis=1), 1.0)
    directions = rotation.equirect_directions(*hw)
    solid_angle = np.sqrt(1.0 - directions[..., 2] ** 2)
    for image, v in zip(images, vectors, strict=True):
        white = (image[..., 0].astype(float) / 255.0) ** 8 * solid_angle
        centre = (directions * white[..., None]).sum(axis=(0, 1))
        assert rotation.angular_error_deg(centre / np.linalg.norm(centre), v) < 3.0
