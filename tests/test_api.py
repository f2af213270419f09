"""The HTTP layer in process (``TestClient``): routes, error mapping, metrics labels."""

from __future__ import annotations

import numpy as np
import pytest

from service.api.errors import INPUT_STATUS
from service.geometry import resample, sphere
from service.io import codecs
from service.synthetic import generate


@pytest.fixture(scope="module")
def room_jpeg() -> bytes:
    room = generate(21, height=256, kind="indoor").rgb
    v = sphere.pitch_roll_to_vector(25.0, 10.0)
    return codecs.encode_image(resample.rotate(room, sphere.align_rotation(v).T), ".jpg")


def post(client, path: str, data: bytes, **params):
    return client.post(path, files={"image": ("pano.jpg", data)}, params=params)


def test_upright_answers_with_the_schema_and_its_timings(app_client, room_jpeg):
    response = post(app_client, "/upright", room_jpeg)
    assert response.status_code == 200
    body = response.json()
    v = sphere.pitch_roll_to_vector(25.0, 10.0)
    assert sphere.angular_error_deg(np.array(body["upright"]), v) < 1.0
    assert set(body["timings_ms"]) == {"decode", "upright", "refine"}
    assert body["input"] == {"width": 512, "height": 256, "format": "jpeg", "notes": []}
    np.testing.assert_allclose(np.array(body["rotation"]) @ body["upright"], [0, 0, 1], atol=1e-9)


@pytest.mark.parametrize(
    "payload, code",
    [
        (b"", "empty_upload"),
        (b"GIF89a not ours", "unsupported_format"),
        (codecs.encode_image(np.zeros((64, 100, 3), np.uint8), ".png"), "not_equirectangular"),
        (b"x" * 2_000_001, "upload_too_large"),
    ],
)
def test_input_errors_get_their_status_and_code(app_client, payload, code):
    response = post(app_client, "/pipeline", payload)
    assert response.status_code == INPUT_STATUS[code]
    assert response.json()["error"]["code"] == code and response.json()["error"]["message"]


def test_a_bad_caller_vector_and_a_bad_option(app_client, room_jpeg):
    response = post(app_client, "/pipeline", room_jpeg, upright="1,2")
    assert response.status_code == 422 and response.json()["error"]["code"] == "invalid_upright"
    response = post(app_client, "/upright", room_jpeg, model="densenet")
    assert response.status_code == 422 and response.json()["error"]["code"] == "invalid_request"


def test_unknown_paths_share_one_metrics_label(app_client):
    for k in range(3):
        assert app_client.get(f"/no/such/path/{k}").status_code == 404
    text = app_client.get("/metrics").text
    assert 'upright360_requests_total{path="other",status="404"}' in text
    assert "/no/such/path" not in text


def test_models_lists_the_engines_manifests(app_client):
    models = app_client.get("/models").json()
    assert set(models) == {"vectorup", "anglesup", "axis", "depth"}
    assert models["vectorup"]["name"] == "vectorup-int8"
