"""The page, end to end in a real browser: Playwright driving Debian's Chromium (installed by
``.ci/run``; no browser download) against a real server on loopback. A screenshot of each run
is kept in ``artifacts/`` (not committed)."""

from __future__ import annotations

import io
import json
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from PIL import Image

from service.geometry import resample, sphere
from service.io import codecs
from service.synthetic import generate
from tests.conftest import MODELS, ROOT
from tests.server import running_server

CHROMIUM = "/usr/bin/chromium"
FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",  # WebGL in software
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]
ARTIFACTS = ROOT / "artifacts"
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def browser_and_url() -> Iterator[tuple[object, str]]:
    from playwright.sync_api import sync_playwright

    assert Path(CHROMIUM).is_file(), "the page tests need Debian's chromium (see .ci/run)"
    with (
        running_server({"UPRIGHT360_MODELS_DIR": str(MODELS)}) as (url, _),
        sync_playwright() as playwright,
    ):
        browser = playwright.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS)
        yield browser, url
        browser.close()


@pytest.fixture(scope="module")
def tilted_file(tmp_path_factory) -> Path:
    room = generate(9, height=256, kind="indoor").rgb
    v = sphere.pitch_roll_to_vector(25.0, -12.0)
    path = tmp_path_factory.mktemp("page") / "tilted.jpg"
    codecs.write_image(path, resample.rotate(room, sphere.align_rotation(v).T))
    pitch, roll = sphere.vector_to_photo_sphere_pose(v)  # the camera's pose, as a Theta writes it
    assert shutil.which("exiftool"), "the page tests need exiftool (see .ci/run)"
    subprocess.run(
        [
            "exiftool",
            "-q",
            "-overwrite_original",
            f"-XMP-GPano:PosePitchDegrees={pitch}",
            f"-XMP-GPano:PoseRollDegrees={roll}",
            "-XMP-GPano:PoseHeadingDegrees=40",
            "-XMP-GPano:InitialViewHeadingDegrees=100",
            str(path),
        ],
        check=True,
    )
    return path


def open_page(browser, url: str, width: int = 1280, height: int = 800):
    page = browser.new_page(viewport={"width": width, "height": height})
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(f"{url}/")
    page.wait_for_selector("body[data-ready=true]", timeout=30_000)
    return page, errors


def drawn(page, selector: str) -> float:
    """The standard deviation of a canvas's pixels on screen (0 for a blank one)."""
    shot = Image.open(io.BytesIO(page.locator(selector).screenshot())).convert("RGB")
    return float(np.asarray(shot, np.float32).std())


def test_a_dropped_panorama_shows_the_api_answer_and_its_views(browser_and_url, tilted_file):
    browser, url = browser_and_url
    ARTIFACTS.mkdir(exist_ok=True)
    page, errors = open_page(browser, url)
    page.set_input_files("#file", str(tilted_file))
    page.wait_for_selector("body[data-result]", timeout=120_000)
    shown = json.loads(page.get_attribute("body", "data-result"))
    with httpx.Client(base_url=url, timeout=120) as http:
        api = http.post(
            "/pipeline",
            params={"threshold_deg": "14", "refine": "true"},
            files={"image": (tilted_file.name, tilted_file.read_bytes())},
        ).json()
    for key in ("upright", "tilt_deg", "pitch_deg", "roll_deg", "confidence", "refined"):
        assert shown[key] == api[key], key
    facts = page.inner_text("#facts")
    assert ", ".join(f"{x:.4f}" for x in api["upright"]) in facts
    assert f"{api['tilt_deg']:.2f}°" in facts and f"{api['confidence']:.3f}" in facts
    source = page.inner_text("dd[data-field='vector from']")
    assert source.startswith("the image, ") and "from the file's pose (pitch 25.00°" in source
    # the viewer opens where the aligned image's written XMP says: 60 degrees right of centre
    assert json.loads(page.get_attribute("#sphere", "data-view"))["lon"] == 240
    assert drawn(page, "#sphere") > 5.0  # the 360 viewer shows the panorama
    assert drawn(page, "#depth") > 5.0 and drawn(page, "#horizon") > 0.5
    unit = " m" if api["depth_metric"] else " (relative)"  # as the depth manifest says
    assert page.inner_text("#depth-far").endswith(unit)
    page.click("#tab-points")
    assert drawn(page, "#points") > 2.0
    page.wait_for_selector("body[data-scene-loaded=true]", timeout=30_000)  # GLTFLoader's
    page.click("#tab-scene")
    assert drawn(page, "#scene") > 5.0  # the glTF mesh, textured with the panorama
    page.locator("#scene").screenshot(path=str(ARTIFACTS / "scene.png"))
    for name in ("aligned", "depth", "ply", "glb"):
        assert page.get_attribute(f"#download-{name}", "href").startswith("blob:")
    page.screenshot(path=str(ARTIFACTS / "page.png"), full_page=True)
    assert not errors, errors
    page.close()


def test_a_partial_photo_sphere_is_shown_with_its_horizon(browser_and_url, tmp_path):
    browser, url = browser_and_url
    room = generate(9, height=256, kind="indoor").rgb
    v = sphere.pitch_roll_to_vector(18.0, 6.0)
    tilted = resample.rotate(room, sphere.align_rotation(v).T)
    path = tmp_path / "phone.jpg"
    codecs.write_image(path, tilted[40:216, 64:448])
    subprocess.run(
        [
            "exiftool",
            "-q",
            "-overwrite_original",
            "-XMP-GPano:FullPanoWidthPixels=512",
            "-XMP-GPano:FullPanoHeightPixels=256",
            "-XMP-GPano:CroppedAreaImageWidthPixels=384",
            "-XMP-GPano:CroppedAreaImageHeightPixels=176",
            "-XMP-GPano:CroppedAreaLeftPixels=64",
            "-XMP-GPano:CroppedAreaTopPixels=40",
            str(path),
        ],
        check=True,
    )
    page, errors = open_page(browser, url)
    page.set_input_files("#file", str(path))
    page.wait_for_selector("body[data-result]", timeout=120_000)
    shown = json.loads(page.get_attribute("body", "data-result"))
    assert shown["input"]["partial"]
    assert drawn(page, "#horizon") > 0.5 and drawn(page, "#sphere") > 5.0
    assert not errors, errors
    page.close()


def test_a_refused_upload_shows_the_services_error(browser_and_url, tmp_path):
    browser, url = browser_and_url
    page, _ = open_page(browser, url)
    bad = tmp_path / "notes.png"
    bad.write_text("not an image at all")
    page.set_input_files("#file", str(bad))
    page.wait_for_selector("#error:not([hidden])", timeout=30_000)
    assert page.inner_text("#error").startswith("unsupported_format: ")
    page.close()


def test_it_fits_a_phone_and_every_control_has_a_label_and_a_keyboard_stop(browser_and_url):
    browser, url = browser_and_url
    page, _ = open_page(browser, url, 390, 844)
    overflow = page.evaluate("document.documentElement.scrollWidth - window.innerWidth")
    assert overflow <= 0
    unlabelled = page.evaluate(
        "[...document.querySelectorAll('input')].filter(i => !i.labels.length).map(i => i.id)"
    )
    assert unlabelled == []
    reached = set()
    for _ in range(12):
        page.keyboard.press("Tab")
        reached.add(page.evaluate("document.activeElement.id"))
    assert {"file", "threshold", "refine", "upright", "go"} <= reached
    page.close()
