"""Faults: a broken model at start, SIGTERM under load, an exception inside one request."""

from __future__ import annotations

import asyncio
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper

from service.geometry import resample, sphere
from service.io import codecs
from service.synthetic import generate
from tests.conftest import MODELS, ROOT
from tests.server import free_port, running_server


def models_copy(folder: Path) -> Path:
    """The shipped models in a folder of the test's own."""
    shutil.copytree(MODELS, folder)
    return folder


def start(models: Path) -> subprocess.Popen:
    env = {**os.environ, "UPRIGHT360_MODELS_DIR": str(models)}
    command = [sys.executable, "-m", "service.cli.main", "serve", "--port", str(free_port())]
    return subprocess.Popen(
        command, env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT
    )


@pytest.mark.slow
@pytest.mark.parametrize("damage", ["missing", "corrupt"])
def test_a_broken_model_file_stops_the_start_within_5_s_naming_it(tmp_path, damage):
    models = models_copy(tmp_path / "models")
    broken = models / "depth.onnx"
    if damage == "missing":
        broken.unlink()
    else:
        broken.write_bytes(b"not an onnx graph" * 100)
    began = time.monotonic()
    process = start(models)
    output, _ = process.communicate(timeout=30)
    assert time.monotonic() - began < 5.0
    assert process.returncode != 0
    assert str(broken) in output.decode(errors="replace")


def tilted_jpeg(height: int, seed: int = 5) -> bytes:
    room = generate(seed, height=height, kind="indoor").rgb
    v = sphere.pitch_roll_to_vector(25.0, -10.0)
    return codecs.encode_image(resample.rotate(room, sphere.align_rotation(v).T), ".jpg")


@pytest.mark.slow
def test_sigterm_lets_requests_in_flight_finish_and_refuses_new_ones():
    body = tilted_jpeg(1024)
    with running_server({"UPRIGHT360_MODELS_DIR": str(MODELS)}) as (url, pid):

        async def scenario() -> tuple[list[int], bool]:
            async with httpx.AsyncClient(base_url=url, timeout=120) as http:
                calls = [
                    asyncio.create_task(http.post("/pipeline", files={"image": ("p.jpg", body)}))
                    for _ in range(3)
                ]
                await asyncio.sleep(0.5)  # the requests are in flight
                os.kill(pid, signal.SIGTERM)
                await asyncio.sleep(0.5)
                try:
                    async with httpx.AsyncClient(base_url=url, timeout=5) as late:
                        await late.get("/healthz")
                    refused = False
                except httpx.TransportError:
                    refused = True
                return [r.status_code for r in await asyncio.gather(*calls)], refused

        statuses, refused = asyncio.run(scenario())
    assert statuses == [200, 200, 200]
    assert refused


def tiny_failing_depth_model(folder: Path) -> None:
    """A test-only depth model that answers a dark image and fails on a bright one: an ``If``
    on the mean input gives an output our code cannot read as one depth map (two maps)."""
    h, w = 16, 32
    mean = helper.make_node("ReduceMean", ["input"], ["mean"], keepdims=0)
    threshold = helper.make_node(
        "Constant", [], ["t"], value=helper.make_tensor("v", TensorProto.FLOAT, [], [0.9])
    )
    bright = helper.make_node("Greater", ["mean", "t"], ["bright"])

    def branch(name: str, maps: int) -> onnx.GraphProto:
        values = np.full((1, maps, h, w), 2.0, np.float32)
        node = helper.make_node(
            "Constant",
            [],
            [f"{name}_out"],
            value=helper.make_tensor(name, TensorProto.FLOAT, values.shape, values.ravel()),
        )
        out = helper.make_tensor_value_info(f"{name}_out", TensorProto.FLOAT, None)
        return helper.make_graph([node], name, [], [out])

    choose = helper.make_node(
        "If", ["bright"], ["depth"], then_branch=branch("two", 2), else_branch=branch("one", 1)
    )
    graph = helper.make_graph(
        [mean, threshold, bright, choose],
        "failing",
        [helper.make_tensor_value_info("input", TensorProto.FLOAT, [None, 3, 64, 128])],
        [helper.make_tensor_value_info("depth", TensorProto.FLOAT, None)],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    onnx.save(model, folder / "failing.onnx")
    manifest = (
        '{"name": "failing", "task": "depth", "file": "failing.onnx", "input": {"name": "input",'
        ' "height": 64, "width": 128, "mean": [0, 0, 0], "std": [1, 1, 1]},'
        ' "output": {"name": "depth", "kind": "depth", "metric": true}}'
    )
    (folder / "failing.json").write_text(manifest)


@pytest.mark.slow
def test_an_exception_in_one_request_leaves_the_others_alone(tmp_path):
    models = models_copy(tmp_path / "models")
    tiny_failing_depth_model(models)
    env = {"UPRIGHT360_MODELS_DIR": str(models), "UPRIGHT360_DEPTH_MODEL": "failing"}
    room = tilted_jpeg(256)
    white = codecs.encode_image(np.full((256, 512, 3), 255, np.uint8), ".png")
    with running_server(env) as (url, _):

        async def scenario() -> list[httpx.Response]:
            async with httpx.AsyncClient(base_url=url, timeout=60) as http:
                calls = [http.post("/pipeline", files={"image": ("w.png", white)})]
                calls += [http.post("/upright", files={"image": ("r.jpg", room)}) for _ in range(3)]
                calls += [http.post("/pipeline", files={"image": ("r.jpg", room)})]
                return await asyncio.gather(*calls)

        failed, *others, dark = asyncio.run(scenario())
        assert failed.status_code == 500 and failed.json()["error"]["code"] == "internal_error"
        assert [r.status_code for r in others] == [200, 200, 200]
        assert dark.status_code == 200  # the same model answers the next, dark, image
        assert httpx.get(f"{url}/healthz").status_code == 200
