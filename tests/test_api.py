"""The HTTP layer in process (``TestClient``): routes, error mapping, metrics labels."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient

from service.api.app import create_app
from service.api.errors import INPUT_STATUS
from service.api.settings import Settings
from service.geometry import resample, sphere
from service.io import codecs
from service.synthetic import generate
from tests.conftest import MODELS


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
    assert body["input"] == {
        "width": 512,
        "height": 256,
        "format": "jpeg",
        "notes": [],
        "photo_sphere": None,
        "partial": False,
    }
    assert body["source"] == "image" and body["metadata_pose"] is None
    np.testing.assert_allclose(np.array(body["rotation"]) @ body["upright"], [0, 0, 1], atol=1e-9)
    assert body["refined"] and body["spread_deg"] is None  # the lines refined one CNN view


def test_the_answer_says_what_each_opinion_on_the_axis_chose(app_client, room_jpeg):
    """AxisUp's and the views' choices, each a frame axis near the true up on a clear room;
    none without refinement, and the views' none where the service runs without them."""
    v = sphere.pitch_roll_to_vector(25.0, 10.0)
    opinions = post(app_client, "/upright", room_jpeg).json()["axis_opinions"]
    assert opinions["agree"] is True
    for name in ("axisup", "views"):
        assert sphere.angular_error_deg(np.array(opinions[name]), v) < 2.0
    assert post(app_client, "/upright", room_jpeg, refine="false").json()["axis_opinions"] is None
    settings = Settings(models_dir=MODELS, views_model="", inference_workers=1)
    with TestClient(create_app(settings)) as alone:
        body = post(alone, "/upright", room_jpeg).json()
        listed = alone.get("/models").json()
    assert body["axis_opinions"]["views"] is None and body["axis_opinions"]["agree"] is None
    assert sphere.angular_error_deg(np.array(body["axis_opinions"]["axisup"]), v) < 2.0
    assert "views" not in listed and "views" in app_client.get("/models").json()


def test_a_spread_is_reported_where_the_cnn_answers_with_its_views(app_client, room_jpeg):
    body = post(app_client, "/upright", room_jpeg, refine="false").json()
    assert body["spread_deg"] >= 0.0  # the 16 horizon views
    body = post(app_client, "/upright", room_jpeg, refine="false", augment="false").json()
    assert body["spread_deg"] is None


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
    assert set(models) == {
        "vectorup",
        "anglesup",
        "axis",
        "views",
        "depth",
        "depth_models",
        "execution_providers",
    }
    assert models["vectorup"]["name"] == "vectorup-int8"
    assert models["execution_providers"] == ["CPUExecutionProvider"]
    (name,) = models["depth_models"]  # the bundled model alone, the default
    bundled = models["depth_models"][name]
    assert name == "depth" and bundled["default"] and bundled["manifest"] == models["depth"]
    assert (bundled["projection"], bundled["kind"], bundled["invariance"]) == (
        "equirectangular",
        "depth",
        "scale",
    )
    assert bundled["file_bytes"] == (MODELS / "depth.onnx").stat().st_size
    assert bundled["input_size"] == [256, 512] and "CPUExecutionProvider" in bundled["providers"]


@pytest.fixture(scope="module")
def guarded_client():
    """The app with an API key and one CORS origin configured."""
    settings = Settings(
        models_dir=MODELS, api_key="s3cret-key", cors_origins=["https://viewer.example"]
    )
    with TestClient(create_app(settings)) as client:
        yield client


def test_an_api_key_guards_everything_but_health_and_readiness(guarded_client, room_jpeg):
    assert guarded_client.get("/healthz").status_code == 200
    assert guarded_client.get("/readyz").status_code == 200
    for key in (None, "wrong", "s3cret-ke", "s3cret-key-and-more"):
        headers = {} if key is None else {"X-API-Key": key}
        response = guarded_client.get("/models", headers=headers)
        assert response.status_code == 401 and response.json()["error"]["code"] == "unauthorized"
        assert post(guarded_client, "/upright", room_jpeg).status_code == 401
    good = {"X-API-Key": "s3cret-key"}
    assert guarded_client.get("/models", headers=good).status_code == 200
    files = {"image": ("p.jpg", room_jpeg)}
    assert guarded_client.post("/upright", files=files, headers=good).status_code == 200


def test_cors_is_off_by_default_and_allows_only_the_configured_origins(app_client, guarded_client):
    origin = {"Origin": "https://viewer.example"}
    assert "access-control-allow-origin" not in app_client.get("/healthz", headers=origin).headers
    allowed = guarded_client.get("/healthz", headers=origin).headers
    assert allowed["access-control-allow-origin"] == "https://viewer.example"
    other = guarded_client.get("/healthz", headers={"Origin": "https://elsewhere.example"})
    assert "access-control-allow-origin" not in other.headers


def test_model_choices_come_from_the_loaded_set_only(app_client, room_jpeg):
    for name in ("../../etc/passwd", "/tmp/x", "upright-int8", "depth"):
        response = post(app_client, "/upright", room_jpeg, model=name)
        assert response.status_code == 422, name


def test_the_pipeline_sends_a_point_cloud_as_a_fourth_part(app_client, room_jpeg):
    response = post(app_client, "/pipeline", room_jpeg, output="multipart", ply="gravity")
    assert response.status_code == 200
    boundary = response.headers["content-type"].split("boundary=")[1].encode()
    parts = response.content.split(b"--" + boundary)[1:-1]
    types = [part.split(b"\r\n")[1].decode() for part in parts]
    assert types == [
        "Content-Type: application/json",
        "Content-Type: image/jpeg",
        "Content-Type: image/x-exr",
        "Content-Type: application/x-ply",
    ]
    ply = parts[3].split(b"\r\n\r\n", 1)[1]
    count = int(ply.split(b"element vertex ")[1].split(b"\n")[0])
    assert ply.startswith(b"ply\nformat binary_little_endian 1.0\n") and 0 < count <= 1 << 18
    response = post(app_client, "/pipeline", room_jpeg, ply="gravity")  # JSON has no parts
    assert response.status_code == 422 and response.json()["error"]["code"] == "invalid_request"


def test_the_orientation_prior_is_an_option_and_the_answer_names_it(app_client, room_jpeg):
    """Both priors answer a 25-degree room alike, the answer names the prior (none without a
    decision), an unknown prior is a 422, and the pipeline says why it rotated."""
    for orientation in ("upright", "any"):
        body = post(app_client, "/upright", room_jpeg, orientation=orientation).json()
        assert body["orientation"] == orientation and not body["abstained"]
        assert sphere.angular_error_deg(body["upright"], sphere.pitch_roll_to_vector(25, 10)) < 1
    assert post(app_client, "/upright", room_jpeg).json()["orientation"] == "upright"
    plain = post(app_client, "/upright", room_jpeg, refine="false").json()
    assert plain["orientation"] is None and not plain["abstained"]
    bad = post(app_client, "/upright", room_jpeg, orientation="ceiling")
    assert bad.status_code == 422 and bad.json()["error"]["code"] == "invalid_request"
    pipeline = post(app_client, "/pipeline", room_jpeg).json()
    assert pipeline["applied"] and pipeline["applied_reason"].endswith("rotated")


def test_the_pipeline_answers_metres_from_the_floor_and_says_how(app_client, room_jpeg):
    body = post(app_client, "/pipeline", room_jpeg, camera_height_m="1.6").json()
    assert body["depth_metric"] and body["scale_source"] == "floor"
    assert body["camera_height_m"] == 1.6 and 0.2 < body["floor_inlier_share"] <= 1.0
    assert body["room_height_m"] is None or body["room_height_m"] > 1.6
    default = post(app_client, "/pipeline", room_jpeg).json()
    assert default["camera_height_m"] == Settings().camera_height_m
    relative = post(app_client, "/pipeline", room_jpeg, metric="false").json()
    assert not relative["depth_metric"] and relative["scale_source"] == "none"
    assert relative["camera_height_m"] is None and relative["scale_reason"]
    bad = post(app_client, "/pipeline", room_jpeg, camera_height_m="0")
    assert bad.status_code == 422 and bad.json()["error"]["code"] == "invalid_request"


def test_the_pipeline_sends_a_gltf_mesh_as_a_last_part(app_client, room_jpeg):
    response = post(
        app_client, "/pipeline", room_jpeg, output="multipart", glb="true", glb_columns="64"
    )
    assert response.status_code == 200
    boundary = response.headers["content-type"].split("boundary=")[1]
    parts = response.content.split(f"--{boundary}".encode())[1:-1]
    head, glb = parts[-1].split(b"\r\n\r\n", 1)
    assert b"model/gltf-binary" in head and glb.startswith(b"glTF")
    inline = post(app_client, "/pipeline", room_jpeg, glb="true")
    assert inline.status_code == 422 and "multipart" in inline.json()["error"]["message"]
    too_fine = post(
        app_client, "/pipeline", room_jpeg, output="multipart", glb="true", glb_columns="5000"
    )
    assert too_fine.status_code == 422


def test_the_pipelines_exr_carries_its_unit_vector_and_rotation(app_client, room_jpeg):
    import base64
    import io

    import OpenEXR

    body = post(app_client, "/pipeline", room_jpeg).json()
    header = OpenEXR.File(io.BytesIO(base64.b64decode(body["depth"]["data"]))).header()
    assert header["depthUnit"] == ("metre" if body["depth_metric"] else "relative")
    assert header["depthScaleSource"] == body["scale_source"]
    np.testing.assert_allclose(header["upVector"], body["upright"], atol=1e-6)
    np.testing.assert_allclose(header["rotationApplied"], body["rotation"], atol=1e-6)
    assert header["depthFrame"] == "input" and body["applied"] and body["derotated"]
