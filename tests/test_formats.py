"""Every accepted kind of input gives the right answer, not only a 200: the same vector and
an aligned image that matches the 8-bit result of the same picture."""

from __future__ import annotations

import base64
import io
import json

import cv2
import numpy as np
import pytest
from PIL import Image

from service.cli.main import main
from service.geometry import resample, sphere
from service.io import codecs
from service.synthetic import generate

V = sphere.pitch_roll_to_vector(28.0, -15.0)


@pytest.fixture(scope="module")
def picture() -> np.ndarray:
    room = generate(33, height=256, kind="indoor").rgb
    return resample.rotate(room, sphere.align_rotation(V).T)


def tiff(image: np.ndarray) -> bytes:
    return codecs.encode_image(image, ".tif")


def pillow(image: Image.Image, **options) -> bytes:
    out = io.BytesIO()
    image.save(out, **options)
    return out.getvalue()


def colour_kinds(rgb: np.ndarray) -> dict[str, bytes]:
    """The same colour picture in every accepted encoding (lossless ones)."""
    alpha = np.full(rgb.shape[:2], 255, np.uint8)
    return {
        "png8": codecs.encode_image(rgb, ".png"),
        "png16": codecs.encode_image(rgb.astype(np.uint16) * 257, ".png"),
        "rgba": codecs.encode_image(np.dstack([rgb, alpha]), ".png"),
        "webp-lossless": cv2.imencode(".webp", rgb[..., ::-1], [cv2.IMWRITE_WEBP_QUALITY, 101])[
            1
        ].tobytes(),
        "tiff8": tiff(rgb),
        "tiff16": tiff(rgb.astype(np.uint16) * 257),
        "tiff-float": tiff(rgb.astype(np.float32) / 255.0),
    }


def grey_kinds(grey: np.ndarray) -> dict[str, bytes]:
    alpha = np.full(grey.shape, 200, np.uint8)
    return {
        "grey8": codecs.encode_image(grey, ".png"),
        "grey16": codecs.encode_image(grey.astype(np.uint16) * 257, ".png"),
        "grey-alpha": pillow(Image.fromarray(np.dstack([grey, alpha]), "LA"), format="PNG"),
    }


def answers(client, data: bytes) -> tuple[np.ndarray, np.ndarray, dict]:
    """(vector, aligned image from /upright?output=image, /pipeline's JSON)."""
    files = {"image": ("pano", data)}
    image = client.post("/upright", files=files, params={"output": "image"})
    assert image.status_code == 200, image.text
    aligned = codecs.decode_image(image.content)
    body = client.post("/pipeline", files=files).json()
    return np.array(body["upright"]), aligned, body


def check_same(reference: tuple, other: tuple, name: str) -> None:
    v_ref, aligned_ref, _ = reference
    v, aligned, body = other
    assert sphere.angular_error_deg(v, v_ref) < 0.05, name
    if aligned.ndim == 3 and aligned_ref.ndim == 2:  # grey+alpha decodes to three equal channels
        assert np.ptp(aligned.astype(int), axis=2).max() <= 1, name
        aligned = aligned[..., 0]
    assert aligned.dtype == np.uint8 and aligned.shape == aligned_ref.shape, name
    difference = np.abs(aligned.astype(float) - aligned_ref.astype(float))
    assert difference.mean() < 1.5 and abs(aligned.mean() - aligned_ref.mean()) < 1.0, name
    inline = codecs.decode_image(base64.b64decode(body["aligned_image"]["data"]))
    assert abs(inline.astype(float).mean() - aligned_ref.mean()) < 1.5, name  # never white


def test_every_colour_encoding_answers_as_the_8bit_picture(app_client, picture):
    kinds = colour_kinds(picture)
    reference = answers(app_client, kinds.pop("png8"))
    assert 40 < reference[1].mean() < 215  # a real picture, neither black nor white
    for name, data in kinds.items():
        check_same(reference, answers(app_client, data), name)


def test_every_grey_encoding_answers_as_the_8bit_grey_picture(app_client, picture):
    kinds = grey_kinds(cv2.cvtColor(picture, cv2.COLOR_RGB2GRAY))
    reference = answers(app_client, kinds.pop("grey8"))
    for name, data in kinds.items():
        check_same(reference, answers(app_client, data), name)


def test_a_palette_png_answers_as_its_own_colours(app_client, picture):
    palette = Image.fromarray(picture).quantize(colors=256)
    data = pillow(palette, format="PNG")
    as_rgb = np.asarray(palette.convert("RGB"))
    check_same(
        answers(app_client, codecs.encode_image(as_rgb, ".png")),
        answers(app_client, data),
        "palette",
    )


def test_the_notes_say_what_changed(app_client, picture):
    cases = {
        "tiff-float": "float pixels converted to 16 bit",
        "rgba": "alpha channel dropped",
    }
    kinds = colour_kinds(picture)
    for name, note in cases.items():
        body = app_client.post("/upright", files={"image": ("p", kinds[name])}).json()
        assert any(n.startswith(note) for n in body["input"]["notes"]), (name, body["input"])


def test_an_exif_orientation_is_applied_and_reported(app_client, picture):
    stored = np.ascontiguousarray(picture[::-1, ::-1])  # turned 180 degrees ...
    exif = Image.Exif()
    exif[0x0112] = 3  # ... and tagged so that a viewer turns it back
    data = pillow(Image.fromarray(stored), format="JPEG", quality=95, exif=exif.tobytes())
    body = app_client.post("/upright", files={"image": ("p.jpg", data)}).json()
    assert "EXIF orientation 3 applied" in body["input"]["notes"]
    assert sphere.angular_error_deg(np.array(body["upright"]), V) < 1.0


def test_the_cli_writes_a_real_aligned_image_from_a_16bit_png(tmp_path, picture):
    source = tmp_path / "in"
    source.mkdir()
    codecs.write_image(source / "deep.png", picture.astype(np.uint16) * 257)
    out = tmp_path / "out"
    assert main(["pipeline", str(source), "--out", str(out)]) == 0
    aligned = codecs.read_image(out / "deep.aligned.jpg")
    assert aligned.dtype == np.uint8 and 40 < aligned.mean() < 215
    assert json.loads((out / "deep.json").read_text())["input"]["format"] == "png"
