"""Integration tests: a real uvicorn server with the shipped models, called through the client."""

from __future__ import annotations

import asyncio
import base64
import io
import json
import struct
import zlib

import cv2
import httpx
import numpy as np
import pytest

from service.api.client import ApiClientError, UprightClient
from service.api.settings import Settings
from service.geometry import resample, sphere
from service.inference.manifest import load_manifest
from service.io import codecs
from service.synthetic import generate
from tests.conftest import MODELS, running_server


@pytest.fixture(scope="module")
def client(server_url):
    with UprightClient(server_url) as c:
        yield c


@pytest.fixture(scope="module")
def room() -> np.ndarray:
    return generate(7, height=512, kind="indoor").rgb


def tilted_jpeg(room: np.ndarray, v: np.ndarray) -> bytes:
    return codecs.encode_image(resample.rotate(room, sphere.align_rotation(v).T), ".jpg")


def png_declaring(width: int, height: int, pixels: bool = True) -> bytes:
    """A PNG that declares a size: a signature and IHDR, then (``pixels``) a tiny IDAT that
    decompresses to far less than the size needs, and IEND (a decompression bomb's shape)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    head = b"\x89PNG\r\n\x1a\n" + chunk(
        b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    )
    if not pixels:
        return head
    return head + chunk(b"IDAT", zlib.compress(b"\x00" * 64)) + chunk(b"IEND", b"")


@pytest.mark.parametrize("pitch_roll", [(0.0, 0.0), (30.0, -20.0), (-45.0, 120.0)])
def test_upright_recovers_a_known_tilt(client, room, pitch_roll):
    v = sphere.pitch_roll_to_vector(*pitch_roll)
    result = client.upright(tilted_jpeg(room, v))
    assert sphere.angular_error_deg(np.array(result.upright), v) < 10
    # a Manhattan room: the vanishing points sharpen the CNN's estimate below a degree
    assert result.refined and result.inliers >= 20 and result.refine_reason.startswith("refined")
    assert sphere.angular_error_deg(np.array(result.upright), v) < 1.0
    coarse = client.upright(tilted_jpeg(room, v), refine=False)
    assert not coarse.refined and coarse.inliers == 0 and coarse.refine_reason is None
    assert np.linalg.norm(result.upright) == pytest.approx(1.0, abs=1e-6)
    q = np.array(result.rotation)
    np.testing.assert_allclose(q @ np.array(result.upright), [0, 0, 1], atol=1e-6)
    assert result.tilt_deg == pytest.approx(sphere.tilt_deg(result.upright), abs=1e-6)
    assert result.model == "vectorup-int8" and result.input.format == "jpeg"
    assert (result.input.width, result.input.height) == (1024, 512)


def test_a_panorama_without_lines_keeps_the_model_vector_and_says_why(client):
    clouds = cv2.GaussianBlur(np.random.default_rng(5).normal(128, 60, (512, 1024)), (0, 0), 6)
    image = np.repeat(np.clip(clouds, 0, 255).astype(np.uint8)[..., None], 3, axis=2)
    result = client.upright(codecs.encode_image(image, ".png"))
    assert not result.refined and result.inliers == 0
    assert "line segments" in result.refine_reason


def test_aligned_image_output(client, room):
    v = sphere.pitch_roll_to_vector(25.0, 10.0)
    png = client.aligned_image(tilted_jpeg(room, v), image_format="png")
    aligned = codecs.decode_image(png)
    assert aligned.shape == (512, 1024, 3)
    # the aligned image is close to the upright original, far closer than the tilted input
    tilted = codecs.decode_image(tilted_jpeg(room, v))
    err_aligned = np.abs(aligned.astype(float) - room).mean()
    assert err_aligned < 0.6 * np.abs(tilted.astype(float) - room).mean()


def test_anglesup_and_no_augmentation(client, room):
    plain = client.upright(
        tilted_jpeg(room, sphere.UP), model="anglesup", augment=False, refine=False
    )
    assert plain.model == "anglesup" and plain.confidence is None and not plain.refined
    lines = client.upright(tilted_jpeg(room, sphere.UP), model="anglesup", augment=False)
    assert lines.refined == (lines.confidence is not None)


@pytest.mark.parametrize(
    "encode",
    [
        lambda img: codecs.encode_image(img, ".png"),
        lambda img: codecs.encode_image(img, ".webp"),
        lambda img: codecs.encode_image(img, ".tif"),
        lambda img: codecs.encode_image((img.astype(np.uint16) * 257), ".png"),
        lambda img: codecs.encode_image(img.mean(axis=2).astype(np.uint8), ".png"),
    ],
    ids=["png", "webp", "tiff", "png16", "grey"],
)
def test_formats_and_bit_depths_accepted(client, room, encode):
    small = room[::2, ::2].copy()
    result = client.upright(encode(small))
    assert result.input.width == 512 and result.input.notes == []


def test_alpha_dropped_and_one_pixel_slack_are_reported(client, room):
    rgba = np.dstack([room[::4, ::4], np.full(room[::4, ::4].shape[:2], 200, np.uint8)])
    result = client.upright(codecs.encode_image(rgba, ".png"))
    assert "alpha channel dropped" in result.input.notes
    off_by_one = np.ascontiguousarray(room[:, :-1])  # 1023 x 512
    result = client.upright(codecs.encode_image(off_by_one, ".png"))
    assert result.input.width == 1023
    assert any("resized from 1023x512" in note for note in result.input.notes)


@pytest.mark.parametrize(
    "payload, status, code",
    [
        (b"definitely not an image", 415, "unsupported_format"),
        (b"", 422, "empty_upload"),
        (png_declaring(20000, 10000), 413, "image_too_large"),
        (png_declaring(1024, 512, pixels=False), 422, "corrupt_image"),
        (b"\xff\xd8\xff\xe0\x00\x10JFIF\x00", 422, "corrupt_image"),
    ],
    ids=["garbage", "empty", "huge-header", "no-pixels", "truncated-jpeg"],
)
def test_bad_inputs_get_clear_errors(client, payload, status, code):
    with pytest.raises(ApiClientError) as info:
        client.upright(payload)
    assert (info.value.status, info.value.code) == (status, code)
    assert info.value.message


def test_not_equirectangular_and_oversized_upload(client, room):
    with pytest.raises(ApiClientError) as info:
        client.upright(codecs.encode_image(room[:, :700], ".png"))
    assert (info.value.status, info.value.code) == (422, "not_equirectangular")
    noise = np.random.default_rng(0).integers(0, 256, (1500, 3000, 3), dtype=np.uint8)
    with pytest.raises(ApiClientError) as info:  # ~13 MB PNG over the 8 MB test limit
        client.upright(codecs.encode_image(noise, ".png"))
    assert (info.value.status, info.value.code) == (413, "upload_too_large")


def test_invalid_options_and_missing_field(client, server_url, room):
    with pytest.raises(ApiClientError) as info:
        client.upright(tilted_jpeg(room, sphere.UP), model="densenet")
    assert info.value.status == 422 and info.value.code == "invalid_request"
    response = httpx.post(f"{server_url}/upright", data={"nothing": "here"})
    assert response.status_code == 422 and response.json()["error"]["code"] == "invalid_request"


def test_server_survives_and_reports(client, room):
    """After bad inputs the same server still answers, and counts what it did."""
    bad = {
        413: codecs.encode_image(
            np.random.default_rng(1).integers(0, 256, (1500, 3000, 3), dtype=np.uint8), ".png"
        ),
        415: b"definitely not an image",
        422: b"",
    }
    for status, payload in bad.items():
        with pytest.raises(ApiClientError) as info:
            client.upright(payload)
        assert info.value.status == status
    assert client.get("/healthz").json() == {"status": "ok"}
    assert client.get("/readyz").json() == {"status": "ready"}
    assert client.upright(tilted_jpeg(room, sphere.UP)).tilt_deg < 10
    metrics = client.get("/metrics").text
    for status in (200, 413, 415, 422):  # error answers are counted with their status too
        assert f'upright360_requests_total{{path="/upright",status="{status}"}}' in metrics
    assert 'upright360_inference_seconds_count{model="vectorup"}' in metrics
    models = client.get("/models").json()
    shipped = json.loads((MODELS / "upright.json").read_text())
    assert models["vectorup"]["input"] == shipped["input"]
    assert models["vectorup"]["output"]["kind"] == "unit_vector"
    assert models["anglesup"]["output"]["kind"] == "polar_azimuth_deg"
    assert models["depth"]["output"]["kind"] == "depth" and models["depth"]["input"]["width"] == 512


@pytest.mark.slow
def test_metrics_of_several_workers_add_up():
    """With ``--workers 2`` every worker counts into one place: /metrics, whichever worker
    answers it, reports the requests of both."""
    with running_server(timeout_s=180.0, workers=2) as url:

        async def calls() -> list[int]:
            async def one() -> int:  # a connection of its own, so both workers get some
                async with httpx.AsyncClient(base_url=url, timeout=30) as http:
                    return (await http.get("/healthz")).status_code

            return await asyncio.gather(*[one() for _ in range(20)])

        assert asyncio.run(calls()) == [200] * 20
        text = httpx.get(f"{url}/metrics", timeout=30).text
        line = next(
            x
            for x in text.splitlines()
            if x.startswith('upright360_requests_total{path="/healthz",status="200"}')
        )
        assert float(line.split()[-1]) == 20


@pytest.mark.slow
def test_full_queue_answers_503_with_retry_after(room):
    body = tilted_jpeg(room, sphere.UP)
    env = {"UPRIGHT360_INFERENCE_WORKERS": "1", "UPRIGHT360_MAX_QUEUE": "0"}
    with running_server(env) as url:

        async def burst() -> list[httpx.Response]:
            async with httpx.AsyncClient(base_url=url, timeout=60) as http:
                calls = [http.post("/upright", files={"image": ("a.jpg", body)}) for _ in range(6)]
                return await asyncio.gather(*calls)

        responses = asyncio.run(burst())
        busy = [r for r in responses if r.status_code == 503]
        assert busy and any(r.status_code == 200 for r in responses)
        assert all(r.headers["Retry-After"] == "2" for r in busy)
        assert busy[0].json()["error"]["code"] == "busy"
        with UprightClient(url) as c:
            assert c.upright(body).tilt_deg < 10  # still serving afterwards


def test_missing_model_stops_startup_naming_the_file(tmp_path):
    with (
        pytest.raises(RuntimeError) as info,
        running_server({"UPRIGHT360_MODELS_DIR": str(tmp_path)}, timeout_s=30),
    ):
        pass
    assert "upright-int8.json" in str(info.value)  # the service's VectorUp: the int8 copy
    corrupt = tmp_path / "corrupt"
    corrupt.mkdir()
    for name in ("upright-int8", "upright-angles", "upright-axis", "upright-views", "depth"):
        manifest = json.loads((MODELS / f"{name}.json").read_text())
        (corrupt / f"{name}.json").write_text(json.dumps(manifest))
        (corrupt / manifest["file"]).write_bytes(b"not an onnx graph")  # all present, all broken
    with (
        pytest.raises(RuntimeError) as info,
        running_server({"UPRIGHT360_MODELS_DIR": str(corrupt)}, timeout_s=30),
    ):
        pass
    assert "upright-int8.onnx" in str(info.value)


def test_pipeline_json_depth_is_a_decodable_exr_of_the_input_size(client, room):
    v = sphere.pitch_roll_to_vector(35.0, 20.0)
    result = client.pipeline(tilted_jpeg(room, v), image_format="png")
    assert result.applied and result.derotated and result.threshold_deg == 14.0
    depth = codecs.decode_depth_exr(base64.b64decode(result.depth.data))
    assert depth.shape == (512, 1024) and depth.dtype == np.float32
    assert (result.depth.width, result.depth.height) == (1024, 512)
    assert np.isfinite(depth).all() and (depth > 0).mean() > 0.95
    aligned = codecs.decode_image(base64.b64decode(result.aligned_image.data))
    assert aligned.shape == (512, 1024, 3) and result.aligned_image.media_type == "image/png"
    assert set(result.timings_ms) >= {"decode", "upright", "align", "depth", "derotate"}


def test_pipeline_with_a_callers_vector_and_kept_alignment(client, room):
    v = sphere.pitch_roll_to_vector(40.0, 0.0)
    result = client.pipeline(tilted_jpeg(room, v), upright=v, derotate=False)
    assert result.model == "caller" and result.confidence is None
    assert not result.refined and result.refine_reason is None
    np.testing.assert_allclose(result.upright, v, atol=1e-9)
    assert result.applied and not result.derotated
    upright_small = client.pipeline(tilted_jpeg(room, sphere.UP), upright=[0.05, 0.0, 1.0])
    assert not upright_small.applied  # 2.9 degrees < psi = 14
    with pytest.raises(ApiClientError) as info:
        client.pipeline(tilted_jpeg(room, v), upright="1,2")
    assert (info.value.status, info.value.code) == (422, "invalid_upright")


def test_pipeline_multipart_answer(server_url, room):
    body = tilted_jpeg(room, sphere.pitch_roll_to_vector(30.0, 30.0))
    response = httpx.post(
        f"{server_url}/pipeline",
        params={"output": "multipart"},
        files={"image": ("a.jpg", body)},
        timeout=60,
    )
    assert response.status_code == 200
    boundary = response.headers["content-type"].split("boundary=")[1]
    parts = [
        p for p in response.content.split(b"--" + boundary.encode()) if p not in (b"", b"--\r\n")
    ]
    assert len(parts) == 3
    heads = [p.split(b"\r\n\r\n", 1) for p in parts]
    assert [h[0].strip() for h in heads] == [
        b"Content-Type: application/json",
        b"Content-Type: image/jpeg",
        b"Content-Type: image/x-exr",
    ]
    meta = json.loads(heads[0][1].rstrip(b"\r\n"))
    assert meta["depth"]["data"] == "" and meta["applied"]
    depth = codecs.decode_depth_exr(heads[2][1][:-2])
    assert depth.shape == (512, 1024)


@pytest.mark.parametrize(
    "fmt, decode",
    [
        ("exr", codecs.decode_depth_exr),
        ("png16", codecs.decode_depth_png16),
        ("npy", lambda data: np.load(io.BytesIO(data))),
    ],
)
def test_depth_endpoint_formats(client, room, fmt, decode):
    depth = decode(client.depth(codecs.encode_image(room, ".jpg"), depth_format=fmt))
    assert depth.shape == (512, 1024) and depth.dtype == np.float32
    assert (depth > 0).mean() > 0.95


def test_depth_exr_answer_is_the_exact_depth_at_the_documented_precision(client, room):
    body = codecs.encode_image(room, ".jpg")
    exact = np.load(io.BytesIO(client.depth(body, depth_format="npy")))
    exr = codecs.decode_depth_exr(client.depth(body, depth_format="exr"))
    bits = Settings().exr_mantissa_bits
    valid = exact > 0
    relative = np.abs(exr[valid].astype(np.float64) - exact[valid]) / exact[valid]
    assert relative.max() <= 2.0 ** -(bits + 1)
    assert np.array_equal(exr, codecs.round_mantissa(exact, bits))


def test_depth_unit_header_follows_the_manifests_metric_flag(server_url, room):
    """``X-Depth-Unit`` says metres only when the served depth manifest says ``metric``."""
    metric = load_manifest(MODELS / "depth.json").output["metric"]
    files = {"image": ("room.jpg", codecs.encode_image(room, ".jpg"), "image/jpeg")}
    response = httpx.post(f"{server_url}/depth", files=files, timeout=60)
    assert response.status_code == 200
    unit = response.headers["X-Depth-Unit"]
    assert unit.startswith("metres") if metric else "not metres" in unit
