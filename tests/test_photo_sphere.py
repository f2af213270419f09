"""Photo Sphere metadata in and out: the GPano pose convention against hand-computed cases, the
safe XMP reader, pose from metadata, partial panoramas, and every aligned output format read
back by exiftool (Debian's libimage-exiftool-perl, installed by .ci/run)."""

from __future__ import annotations

import base64
import json
import math
import shutil
import subprocess
from pathlib import Path

import httpx
import numpy as np
import pytest
from PIL import Image, ImageCms

from service.cli.main import main
from service.geometry import resample, sphere
from service.io import codecs, metadata, xmp
from service.io.decode import DecodeLimits, decode_panorama
from service.pipeline.photo_sphere import metadata_pose
from service.synthetic import generate
from tests.hostile import extended_xmp_segment, rss_mb, xmp_cases
from tests.server import running_server

MODELS = Path(__file__).resolve().parent.parent / "models"
POSE = (18.0, -9.0, 33.0)  # pitch, roll, heading of the Theta-style capture, degrees


def exiftool(*args: str) -> dict:
    """exiftool's JSON (-G1: tag groups) of one file; the tests need the real reader."""
    assert shutil.which("exiftool"), "the Photo Sphere tests need exiftool (see .ci/run)"
    out = subprocess.run(
        ["exiftool", "-j", "-G1", "-n", *args], capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout)[0]


def exiftool_write(path: Path, *tags: str) -> None:
    assert shutil.which("exiftool"), "the Photo Sphere tests need exiftool (see .ci/run)"
    subprocess.run(["exiftool", "-q", "-overwrite_original", *tags, str(path)], check=True)


def tilted_room(height: int = 512) -> tuple[np.ndarray, np.ndarray]:
    """A synthetic room seen by a camera at ``POSE`` and that pose's up vector."""
    v = sphere.photo_sphere_pose_to_vector(POSE[0], POSE[1])
    room = generate(21, height=height, kind="indoor").rgb
    return resample.rotate(room, sphere.align_rotation(v).T), v


# --- the convention, by hand ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("pitch", "roll", "expected"),
    [
        (0.0, 0.0, (0.0, 0.0, 1.0)),
        (30.0, 0.0, (0.5, 0.0, math.sqrt(3) / 2)),  # the image centre looks 30 deg up
        (0.0, 30.0, (0.0, 0.5, math.sqrt(3) / 2)),  # right side down: up leans to the left (+y)
        (-45.0, 0.0, (-math.sqrt(0.5), 0.0, math.sqrt(0.5))),
        (0.0, 180.0, (0.0, 0.0, -1.0)),
        (90.0, 0.0, (1.0, 0.0, 0.0)),
    ],
)
def test_the_pose_convention_gives_the_hand_computed_up_vectors(pitch, roll, expected):
    np.testing.assert_allclose(
        sphere.photo_sphere_pose_to_vector(pitch, roll), expected, atol=1e-12
    )


def test_pitch_and_roll_mean_what_the_specification_says_about_the_image():
    # pitch: the image centre (+x) lies `pitch` above the world's horizon
    v = sphere.photo_sphere_pose_to_vector(25.0, 0.0)
    centre = sphere.align_rotation(v) @ np.array([1.0, 0.0, 0.0])
    assert math.degrees(math.asin(centre[2])) == pytest.approx(25.0, abs=1e-9)
    # roll: the horizon turns counterclockwise in the image, so the right of the view (-y)
    # sees the world above the horizon and the left below it
    v = sphere.photo_sphere_pose_to_vector(0.0, 20.0)
    world = sphere.align_rotation(v)
    right, left = world @ np.array([0.0, -1.0, 0.0]), world @ np.array([0.0, 1.0, 0.0])
    assert math.degrees(math.asin(left[2])) == pytest.approx(20.0, abs=1e-9)
    assert math.degrees(math.asin(right[2])) == pytest.approx(-20.0, abs=1e-9)


def test_the_pose_round_trips():
    rng = np.random.default_rng(4)
    for pitch, roll in zip(rng.uniform(-89, 89, 50), rng.uniform(-179, 179, 50), strict=True):
        back = sphere.vector_to_photo_sphere_pose(sphere.photo_sphere_pose_to_vector(pitch, roll))
        assert back == pytest.approx((pitch, roll), abs=1e-9)


# --- the reader ---------------------------------------------------------------------------------


def test_properties_are_read_as_attributes_and_as_elements():
    packet = (
        f'<x:xmpmeta xmlns:x="adobe:ns:meta/"><rdf:RDF xmlns:rdf="{xmp.RDF_NS}">'
        f'<rdf:Description xmlns:GPano="{xmp.GPANO_NS}" GPano:PosePitchDegrees="-4.5">'
        "<GPano:PoseRollDegrees> 7.25 </GPano:PoseRollDegrees>"
        "<GPano:ProjectionType>equirectangular</GPano:ProjectionType>"
        "</rdf:Description></rdf:RDF></x:xmpmeta>"
    ).encode()
    found = xmp.photo_sphere(xmp.read_packet(packet).gpano)
    assert (found.pitch_deg, found.roll_deg, found.projection) == (-4.5, 7.25, "equirectangular")


@pytest.mark.parametrize(
    "packet",
    [
        b'<?xml version="1.0"?><!DOCTYPE x [<!ENTITY a "aaaa"><!ENTITY b "&a;&a;&a;">]><x>&b;</x>',
        b'<!DOCTYPE x [<!ENTITY e SYSTEM "file:///etc/passwd">]><x>&e;</x>',
        b"<x:xmpmeta><unclosed>",
        b"<x>" + b" " * (xmp.MAX_XMP_BYTES + 1) + b"</x>",
    ],
    ids=["entity expansion", "external entity", "malformed", "huge"],
)
def test_hostile_packets_are_refused_by_the_reader(packet):
    with pytest.raises(xmp.XmpError):
        xmp.read_packet(packet)


def test_a_written_packet_is_read_back_by_our_reader_and_by_exiftool(tmp_path):
    written = xmp.PhotoSphere(
        projection="equirectangular", use_panorama_viewer=True, heading_deg=12.5, roll_deg=-3.0
    )
    rgb = generate(2, height=64, kind="indoor").rgb
    path = tmp_path / "pano.jpg"
    packet = xmp.write_packet(written)
    path.write_bytes(
        metadata.embed_metadata(codecs.encode_image(rgb, ".jpg"), "jpeg", None, None, packet)
    )
    assert xmp.photo_sphere(xmp.read_packet(packet).gpano) == written
    tags = exiftool(str(path))
    assert tags["XMP-GPano:PoseHeadingDegrees"] == 12.5 and tags["XMP-GPano:PoseRollDegrees"] == -3


def test_extended_xmp_is_assembled_from_its_chunks(tmp_path):
    """A JPEG whose GPano properties live in an Extended XMP packet split in two chunks; exiftool
    reading the same properties shows the layout is the standard one."""
    guid = "0123456789ABCDEF0123456789ABCDEF"
    main = (
        f'<x:xmpmeta xmlns:x="adobe:ns:meta/"><rdf:RDF xmlns:rdf="{xmp.RDF_NS}">'
        f'<rdf:Description xmlns:xmpNote="{xmp.XMP_NOTE_NS}" xmpNote:HasExtendedXMP="{guid}"/>'
        "</rdf:RDF></x:xmpmeta>"
    ).encode()
    extended = xmp.write_packet(xmp.PhotoSphere(pitch_deg=6.0, roll_deg=-2.0))
    half = len(extended) // 2
    rgb = generate(2, height=64, kind="indoor").rgb
    data = bytearray(
        metadata.embed_metadata(codecs.encode_image(rgb, ".jpg"), "jpeg", None, None, main)
    )
    for offset, part in ((half, extended[half:]), (0, extended[:half])):  # out of order
        data[2:2] = extended_xmp_segment(guid, len(extended), offset, part)
    path = tmp_path / "extended.jpg"
    path.write_bytes(bytes(data))
    found = metadata.read_metadata(bytes(data), "jpeg").photo_sphere
    assert (found.pitch_deg, found.roll_deg) == (6.0, -2.0)
    tags = exiftool(str(path))
    assert tags["XMP-GPano:PosePitchDegrees"] == 6 and tags["XMP-GPano:PoseRollDegrees"] == -2


@pytest.mark.parametrize("suffix", [".jpg", ".png", ".webp"])
def test_a_pose_written_by_exiftool_is_read_from_every_format(tmp_path, suffix):
    path = tmp_path / f"pano{suffix}"
    codecs.write_image(path, generate(2, height=64, kind="indoor").rgb)
    exiftool_write(path, "-XMP-GPano:PosePitchDegrees=11.5", "-XMP-GPano:PoseRollDegrees=-4")
    decoded = decode_panorama(path.read_bytes(), DecodeLimits())
    found = decoded.metadata.photo_sphere
    assert (found.pitch_deg, found.roll_deg) == (11.5, -4.0), decoded.notes


# --- the service --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def server():
    with running_server({"UPRIGHT360_MODELS_DIR": str(MODELS)}) as (url, pid):
        yield url, pid


def post(url: str, path: str, data: bytes, **params) -> httpx.Response:
    return httpx.post(f"{url}{path}", files={"image": ("p", data)}, params=params, timeout=120)


@pytest.fixture(scope="module")
def theta_jpeg(tmp_path_factory) -> tuple[bytes, np.ndarray]:
    """A tilted room as a Theta writes it: the pose in GPano, camera EXIF, an ICC profile,
    a GPS position, made with exiftool; stored upside down with EXIF orientation 3."""
    image, v = tilted_room()
    folder = tmp_path_factory.mktemp("theta")
    path = folder / "theta.jpg"
    profile = folder / "srgb.icc"
    profile.write_bytes(ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes())
    Image.fromarray(np.ascontiguousarray(image[::-1, ::-1])).save(path, quality=92)
    pitch, roll, heading = POSE
    exiftool_write(
        path,
        "-XMP-GPano:ProjectionType=equirectangular",
        "-XMP-GPano:UsePanoramaViewer=True",
        f"-XMP-GPano:PosePitchDegrees={pitch}",
        f"-XMP-GPano:PoseRollDegrees={roll}",
        f"-XMP-GPano:PoseHeadingDegrees={heading}",
        "-XMP-GPano:InitialViewHeadingDegrees=90",
        "-IFD0:Orientation#=3",
        "-IFD0:Make=RICOH",
        "-IFD0:Model=RICOH THETA Z1",
        "-ExifIFD:DateTimeOriginal=2026:11:30 09:15:00",
        "-GPSLatitude=48.8566",
        "-GPSLatitudeRef=N",
        "-GPSLongitude=2.3522",
        "-GPSLongitudeRef=E",
        f"-ICC_Profile<={profile}",
    )
    return path.read_bytes(), v


def test_the_pose_from_metadata_is_used_without_a_model(server, theta_jpeg):
    url, _ = server
    data, _ = theta_jpeg
    expected = sphere.photo_sphere_pose_to_vector(POSE[0], POSE[1])
    for route in ("/upright", "/pipeline"):
        body = post(url, route, data, metadata="use").json()
        assert body["source"] == "metadata" and body["model"] == "metadata"
        assert sphere.angular_error_deg(np.array(body["upright"]), expected) < 0.01
        assert sphere.angular_error_deg(np.array(body["metadata_upright"]), expected) < 0.01
        assert "upright" not in body["timings_ms"]  # no upright model ran
        pose = body["metadata_pose"]
        assert (pose["pitch_deg"], pose["roll_deg"], pose["heading_deg"]) == POSE


def test_the_image_and_the_metadata_pose_are_compared(server, theta_jpeg, tmp_path):
    url, _ = server
    data, v = theta_jpeg
    body = post(url, "/upright", data).json()  # metadata=prior, the default
    assert body["source"] == "image" and body["orientation"] == "metadata"
    assert sphere.angular_error_deg(np.array(body["upright"]), v) < 1.0
    assert body["metadata_angle_deg"] < 1.0 and not body["metadata_disagrees"]
    stale = tmp_path / "stale.jpg"  # a pose 12 degrees off the truth: said, not used
    stale.write_bytes(data)
    exiftool_write(stale, f"-XMP-GPano:PosePitchDegrees={POSE[0] - 12}")
    body = post(url, "/upright", stale.read_bytes(), metadata="ignore").json()
    assert sphere.angular_error_deg(np.array(body["upright"]), v) < 1.0
    assert body["metadata_disagrees"] and body["metadata_angle_deg"] > 10.0


@pytest.mark.parametrize("image_format", ["jpeg", "png", "webp"])
def test_exiftool_reads_back_every_tag_of_each_aligned_output(
    server, theta_jpeg, tmp_path, image_format
):
    url, _ = server
    data, _ = theta_jpeg
    response = post(url, "/upright", data, output="image", image_format=image_format)
    assert response.status_code == 200
    path = tmp_path / f"aligned.{image_format}"
    path.write_bytes(response.content)
    tags = exiftool(str(path))
    height, width = codecs.decode_image(response.content).shape[:2]
    assert tags["XMP-GPano:ProjectionType"] == "equirectangular"
    assert tags["XMP-GPano:UsePanoramaViewer"] in (True, 1)
    assert (tags["XMP-GPano:FullPanoWidthPixels"], tags["XMP-GPano:FullPanoHeightPixels"]) == (
        width,
        height,
    )
    assert tags["XMP-GPano:CroppedAreaImageWidthPixels"] == width
    assert tags["XMP-GPano:CroppedAreaImageHeightPixels"] == height
    assert (tags["XMP-GPano:CroppedAreaLeftPixels"], tags["XMP-GPano:CroppedAreaTopPixels"]) == (
        0,
        0,
    )
    assert tags["XMP-GPano:PosePitchDegrees"] == 0 and tags["XMP-GPano:PoseRollDegrees"] == 0
    assert tags["XMP-GPano:PoseHeadingDegrees"] == POSE[2]  # the input's heading kept
    assert tags["XMP-GPano:InitialViewHeadingDegrees"] == 90
    assert tags["IFD0:Make"] == "RICOH" and tags["IFD0:Model"] == "RICOH THETA Z1"
    assert tags["ExifIFD:DateTimeOriginal"] == "2026:11:30 09:15:00"
    assert tags["IFD0:Orientation"] == 1  # it was applied to the pixels
    assert "sRGB" in tags["ICC_Profile:ProfileDescription"]
    assert not any(key.startswith("GPS:") for key in tags)  # location off by default


def test_the_location_passes_through_when_the_setting_says_so(theta_jpeg, tmp_path):
    data, _ = theta_jpeg
    with running_server(
        {"UPRIGHT360_MODELS_DIR": str(MODELS), "UPRIGHT360_KEEP_LOCATION": "true"}
    ) as (url, _):
        response = post(url, "/upright", data, output="image", metadata="use")
    path = tmp_path / "located.jpg"
    path.write_bytes(response.content)
    assert exiftool(str(path))["GPS:GPSLatitude"] == pytest.approx(48.8566, abs=1e-4)


def test_a_level_unrotated_output_carries_its_own_small_pose(server, tmp_path):
    url, _ = server
    room = generate(5, height=256, kind="indoor").rgb
    v = sphere.photo_sphere_pose_to_vector(4.0, 3.0)  # below psi: not rotated
    data = codecs.encode_image(resample.rotate(room, sphere.align_rotation(v).T), ".jpg")
    body = post(url, "/pipeline", data).json()
    assert not body["applied"]
    path = tmp_path / "level.jpg"
    path.write_bytes(base64.b64decode(body["aligned_image"]["data"]))
    tags = exiftool(str(path))
    assert tags["XMP-GPano:PosePitchDegrees"] == pytest.approx(4.0, abs=1.0)
    assert tags["XMP-GPano:PoseRollDegrees"] == pytest.approx(3.0, abs=1.0)


# --- partial panoramas --------------------------------------------------------------------------


def crop_of(
    image: np.ndarray, tmp_path: Path, left: int, top: int, width: int, height: int
) -> bytes:
    """A crop of a full panorama written as a phone writes a partial photo sphere."""
    columns = (left + np.arange(width)) % image.shape[1]
    path = tmp_path / "partial.jpg"
    codecs.write_image(path, image[top : top + height][:, columns])
    exiftool_write(
        path,
        "-XMP-GPano:ProjectionType=equirectangular",
        f"-XMP-GPano:FullPanoWidthPixels={image.shape[1]}",
        f"-XMP-GPano:FullPanoHeightPixels={image.shape[0]}",
        f"-XMP-GPano:CroppedAreaImageWidthPixels={width}",
        f"-XMP-GPano:CroppedAreaImageHeightPixels={height}",
        f"-XMP-GPano:CroppedAreaLeftPixels={left}",
        f"-XMP-GPano:CroppedAreaTopPixels={top}",
    )
    return path.read_bytes()


def test_a_partial_panorama_is_answered_in_its_full_sphere(server, tmp_path):
    url, _ = server
    image, _ = tilted_room()
    png = codecs.encode_image(image, ".png")
    full = post(url, "/pipeline", png, output="json", image_format="png").json()
    left, top, width, height = 880, 70, 760, 380  # wraps around the seam; no poles
    crop = crop_of(image, tmp_path, left, top, width, height)
    body = post(url, "/pipeline", crop, output="json", image_format="png").json()
    assert body["input"]["partial"] and body["applied"]
    assert sphere.angular_error_deg(np.array(body["upright"]), np.array(full["upright"])) < 1.0
    aligned = codecs.decode_image(base64.b64decode(body["aligned_image"]["data"]))
    reference = codecs.decode_image(base64.b64decode(full["aligned_image"]["data"]))
    assert aligned.shape == reference.shape == image.shape
    captured = np.zeros(image.shape[:2], bool)
    captured[top : top + height, (left + np.arange(width)) % image.shape[1]] = True
    coverage = resample.rotate(captured.astype(np.float32), np.array(body["rotation"]))
    difference = np.abs(aligned.astype(float) - reference.astype(float)).mean(axis=2)
    assert np.median(difference[coverage > 0.99]) < 8.0  # the crop lands where the full one would
    assert aligned[coverage < 0.01].max() == 0  # nothing invented outside it
    depth = codecs.decode_depth_exr(base64.b64decode(body["depth"]["data"]))
    assert depth.shape == image.shape[:2]
    assert np.all(depth[~captured] == 0) and np.mean(depth[captured] > 0) > 0.95
    as_given = codecs.decode_depth_exr(post(url, "/depth", crop).content)  # no alignment
    assert as_given.shape == image.shape[:2]
    assert np.all(as_given[~captured] == 0) and np.mean(as_given[captured] > 0) > 0.95


def test_inconsistent_cropped_area_fields_get_their_own_422(server, tmp_path):
    url, _ = server
    image, _ = tilted_room(256)
    path = tmp_path / "bad.jpg"
    codecs.write_image(path, image[:200, :400])
    exiftool_write(
        path,
        "-XMP-GPano:FullPanoWidthPixels=512",
        "-XMP-GPano:FullPanoHeightPixels=256",
        "-XMP-GPano:CroppedAreaImageWidthPixels=400",
        "-XMP-GPano:CroppedAreaImageHeightPixels=200",
        "-XMP-GPano:CroppedAreaTopPixels=100",  # 100 + 200 rows > 256
    )
    response = post(url, "/upright", path.read_bytes())
    assert response.status_code == 422
    assert response.json()["error"]["code"] == "invalid_cropped_area"


def test_hostile_xmp_is_answered_as_documented_without_memory_growth(server):
    url, pid = server
    before = rss_mb(pid)
    for case in xmp_cases():
        response = httpx.post(f"{url}/upright", **case.request(), timeout=120)
        assert response.status_code == case.status, (case.name, response.text)
        if case.code:
            assert response.json()["error"]["code"] == case.code
        else:
            assert any("XMP" in note for note in response.json()["input"]["notes"]), case.name
    assert rss_mb(pid) - before < 50


@pytest.mark.parametrize("remote", [False, True], ids=["in process", "through the server"])
def test_the_batch_command_answers_a_partial_photo_sphere_with_its_metadata(
    server, tmp_path, remote
):
    url, _ = server
    image, _ = tilted_room(256)
    inputs = tmp_path / "in"
    inputs.mkdir()
    (inputs / "phone.jpg").write_bytes(crop_of(image, tmp_path, 40, 30, 512, 190))
    out = tmp_path / "out"
    command = ["pipeline", str(inputs), "--out", str(out), "--ply", "camera", "--glb"]
    assert main([*command, *(["--url", url] if remote else [])]) == 0
    answer = json.loads((out / "phone.json").read_text())
    assert answer["input"]["partial"] and answer["source"] == "image"
    depth = codecs.read_depth_exr(out / "phone.depth.exr")
    assert depth.shape == image.shape[:2] and np.all(depth[:30] == 0)  # the rows not captured
    tags = exiftool(str(out / "phone.aligned.jpg"))
    assert tags["XMP-GPano:FullPanoWidthPixels"] == 512
    assert tags["XMP-GPano:PosePitchDegrees"] == 0 and tags["XMP-GPano:PoseRollDegrees"] == 0
    assert (out / "phone.glb").read_bytes()[:4] == b"glTF"


def test_the_rotate_command_writes_the_pose_it_made(tmp_path):
    room, tilted, level = tmp_path / "room.jpg", tmp_path / "tilted.jpg", tmp_path / "level.webp"
    codecs.write_image(room, generate(3, height=128, kind="indoor").rgb)
    exiftool_write(room, "-IFD0:Make=RICOH", "-XMP-GPano:PoseHeadingDegrees=70")
    assert main(["rotate", str(room), str(tilted), "--pitch-roll", "20", "-35"]) == 0
    found = decode_panorama(tilted.read_bytes(), DecodeLimits()).metadata
    pose = metadata_pose(found.photo_sphere)
    assert (pose.pitch_deg, pose.roll_deg, pose.heading_deg) == (20.0, 35.0, 70.0)
    assert sphere.angular_error_deg(pose.vector, sphere.pitch_roll_to_vector(20, -35)) < 1e-3
    up = ",".join(map(str, pose.vector))
    assert main(["rotate", str(tilted), str(level), "--align", *up.split(",")]) == 0
    tags = exiftool(str(level))
    assert tags["XMP-GPano:PosePitchDegrees"] == 0 and tags["XMP-GPano:PoseRollDegrees"] == 0
    assert tags["IFD0:Make"] == "RICOH"


def test_an_exif_block_that_cannot_be_carried_over_is_said_so(server, tmp_path):
    """A damaged EXIF block (no TIFF byte order) is left out of every aligned output, and
    each answer says so: the image's header, the pipeline's JSON, the batch's JSON."""
    url, _ = server
    payload = b"Exif\x00\x00" + b"XX\x00\x2a\x00\x00\x00\x08"
    segment = b"\xff\xe1" + (len(payload) + 2).to_bytes(2, "big") + payload
    plain = codecs.encode_image(generate(3, 128).rgb, ".jpg")
    damaged = plain[:2] + segment + plain[2:]
    said = "EXIF could not be carried over"
    image = post(url, "/upright", damaged, output="image")
    assert image.status_code == 200 and said in image.headers["X-Upright-Notes"]
    assert "X-Upright-Notes" not in post(url, "/upright", plain, output="image").headers
    assert metadata.read_metadata(image.content, "JPEG").exif is None
    answer = post(url, "/pipeline", damaged).json()
    assert any(said in note for note in answer["input"]["notes"])
    inputs, out = tmp_path / "in", tmp_path / "out"
    inputs.mkdir()
    (inputs / "damaged.jpg").write_bytes(damaged)
    assert main(["upright", str(inputs), "--out", str(out), "--aligned"]) == 0
    notes = json.loads((out / "damaged.json").read_text())["input"]["notes"]
    assert any(said in note for note in notes)
