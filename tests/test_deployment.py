"""What can be checked of the containers without a Docker engine, and the OpenAPI contract."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile

import yaml

from service.api.openapi import schema
from service.api.settings import Settings
from tests.conftest import ROOT
from tests.test_readme import readme_commands


def test_committed_openapi_matches_the_app():
    committed = json.loads((ROOT / "openapi" / "openapi.json").read_text())
    assert committed == schema(), "regenerate: python -m service.api.openapi > openapi/openapi.json"
    paths = set(committed["paths"])
    assert {
        "/upright",
        "/depth",
        "/pipeline",
        "/healthz",
        "/readyz",
        "/metrics",
        "/models",
    } <= paths


def test_compose_file_names_image_port_healthcheck_and_limits():
    compose = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    service = compose["services"]["upright360"]
    assert service["image"].startswith("upright360:")
    assert service["build"] == "."
    assert any(str(p).endswith(":8000") for p in service["ports"])
    assert "/readyz" in " ".join(service["healthcheck"]["test"])
    assert service["deploy"]["resources"]["limits"]["memory"]
    assert all(k.startswith("UPRIGHT360_") for k in service["environment"])
    # every variable is a setting, and the models it names ship
    names = {k.removeprefix("UPRIGHT360_").lower(): v for k, v in service["environment"].items()}
    assert set(names) <= set(Settings.model_fields), set(names) - set(Settings.model_fields)
    for key in ("upright_model", "angles_model", "depth_model"):
        if key in names:
            assert (ROOT / "models" / f"{names[key]}.json").is_file(), names[key]


def test_dockerfile_builds_a_wheel_and_ships_only_the_runtime_and_models():
    text = (ROOT / "Dockerfile").read_text()
    build, runtime = text.split("\nFROM ", 2)[1:]
    assert "\nARG BASE=debian:bookworm-slim\n" in text  # Debian's Python (tests/test_container.py)
    assert build.startswith("${BASE} AS build") and "pip wheel" in build
    assert runtime.startswith("${BASE}\n") and "ARG ONNXRUNTIME=onnxruntime" in runtime
    assert "COPY training" not in text and "COPY tests" not in text
    runtime_lines = runtime.splitlines()
    assert "COPY --from=build /wheels /wheels" in runtime and " -e " not in runtime
    _, install_test = readme_commands()
    assert '"upright360", "serve"' in runtime and "pytest" in install_test
    assert any(line.startswith("USER ") and "root" not in line for line in runtime_lines)
    assert "HEALTHCHECK" in runtime and "/readyz" in runtime
    assert "COPY models ./models" in runtime


def test_compose_profiles_for_a_proxy_and_a_ray_cluster_use_the_projects_image():
    services = yaml.safe_load((ROOT / "docker-compose.yml").read_text())["services"]
    assert services["proxy"]["profiles"] == ["proxy"]
    conf = (ROOT / "deploy" / "nginx.conf").read_text()
    assert "least_conn;" in conf and "server upright360:8000;" in conf
    for name in ("ray-head", "ray-worker", "archive-job"):
        assert services[name]["profiles"] == ["ray"]
        assert services[name]["build"]["args"]["EXTRAS"] == "ray"
    assert "--head" in services["ray-head"]["command"]
    assert "ray-head:6379" in " ".join(services["archive-job"]["command"])


def test_the_gpu_variant_is_the_same_image_with_onnxruntime_gpu():
    """Built and run nowhere here (no GPU): what its compose profile says."""
    gpu = yaml.safe_load((ROOT / "docker-compose.yml").read_text())["services"]["upright360-gpu"]
    assert gpu["profiles"] == ["gpu"] and gpu["build"]["args"]["ONNXRUNTIME"].startswith(
        "onnxruntime-gpu"
    )
    providers = json.loads(gpu["environment"]["UPRIGHT360_EXECUTION_PROVIDERS"])
    assert providers[0] == "CUDAExecutionProvider"
    assert Settings(execution_providers=providers).execution_providers == providers
    assert gpu["deploy"]["resources"]["reservations"]["devices"][0]["driver"] == "nvidia"


def test_compose_runs_on_a_read_only_root_filesystem():
    service = yaml.safe_load((ROOT / "docker-compose.yml").read_text())["services"]["upright360"]
    assert service["read_only"] is True and "/tmp" in service["tmpfs"]


def test_the_wheel_holds_the_runtime_package_only(tmp_path):
    """What the image's first stage builds from service/ alone: installs and imports."""
    source = tmp_path / "src"
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    shutil.copytree(ROOT / "service", source / "service")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path / "wheels"),
            str(source),
        ],
        check=True,
        capture_output=True,
    )
    (wheel,) = (tmp_path / "wheels").glob("upright360-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert any(n.startswith("service/api/") for n in names)
    assert not any(n.startswith(("training/", "tests/", "bench/")) for n in names)


def _threads_after_import(code: str, env: dict[str, str]) -> int:
    out = subprocess.run(
        [sys.executable, "-c", f"{code}; import os; print(len(os.listdir('/proc/self/task')))"],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    return int(out.stdout.strip())


def test_importing_the_service_first_keeps_openblas_to_one_thread():
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    # numpy's OpenBLAS starts its worker threads when numpy loads; after the service, none
    assert _threads_after_import("import service, numpy", env) == 1
    # a value the operator set is kept
    explicit = _threads_after_import("import service, numpy", {**env, "OPENBLAS_NUM_THREADS": "2"})
    assert explicit == min(2, os.cpu_count() or 1)
