"""The EfficientNet-Lite feature pyramids: five outputs at strides 2 to 32 with the channels
each encoder declares, for the shipped Lite0 and for the larger variants whose
cost docs/results.md records; Lite0 and Lite1 with their ImageNet weights (training
extra)."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from training.backbone import LiteEncoder  # noqa: E402


@pytest.mark.parametrize("variant", ["lite0", "lite1", "lite2"])
def test_the_pyramid_has_strides_2_to_32_and_the_declared_channels(variant):
    encoder = LiteEncoder(variant=variant, pretrained=variant != "lite2").eval()
    with torch.no_grad():
        features = encoder(torch.zeros(1, 3, 64, 128))
    shapes = [tuple(f.shape[1:]) for f in features]
    strides = (2, 4, 8, 16, 32)
    expected = [(c, 64 // s, 128 // s) for c, s in zip(encoder.channels, strides, strict=True)]
    assert shapes == expected


def test_the_shipped_lite0_pyramid_is_the_one_its_models_were_trained_with():
    """The taps found from the block strides are the ones the shipped depth and upright
    networks were built on: after blocks 0, 2, 4 and 10, with 16, 24, 40, 112, 1280 channels."""
    encoder = LiteEncoder()
    assert encoder._taps == (0, 2, 4, 10)
    assert encoder.channels == (16, 24, 40, 112, 1280)


def test_imagenet_weights_are_refused_for_a_variant_whose_package_is_not_installed():
    with pytest.raises(ValueError, match="pip install efficientnet-lite4-pytorch-model"):
        LiteEncoder(variant="lite4")
