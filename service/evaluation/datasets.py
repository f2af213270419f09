"""The real upright panoramas (folders with a ``SOURCES.tsv``) and their fixed splits.

Three collections are read: ``panoramas/`` (a ``repo`` column: the source repository),
``hdri/`` (a ``source`` column: HDRI environment maps, one place each) and ``camera/`` (a
``camera_or_render`` column: photos as 360 cameras deliver them, from two repositories). The
split unit is the *group*, so that near-duplicates of one house or one place never land on
both sides:

- ``panoramas/``: the source repository; validation = ``VALIDATION_REPOS`` (9 images, the
  split of earlier releases, kept so that its figures stay comparable);
- ``hdri/``: the place, the first word of the asset name (``GoldenGateBridge3`` and
  ``golden_gate_hills`` are both ``golden``); validation = the places whose SHA-256 (first 8
  hex digits as an integer) is divisible by 3;
- ``camera/``: the place, the asset name without a trailing ``-<digit>`` (``bma-0`` and
  ``bma-1`` are ``bma``), the library halls one place (``CAMERA_PLACES``, as the folder's
  README asks); validation by the same hash rule as ``hdri/``.

The rules were written down before any result on these images was seen (42 HDRI images: 28
outdoor, 14 indoor; with ``panoramas/``, 51 validation images, 30 outdoor and 21 indoor;
``camera/`` gives 5 more, 2 indoor). Inside the training split, ``selection_fold`` holds out
the groups whose hash is 1 modulo 7, for choosing checkpoints and parameters without the
validation split (no camera place falls there).

Each panorama has a *source type* (``SOURCE_TYPES``): ``camera`` (a camera's photo: ``camera/``
and the real photos of ``panoramas/``), ``hdri`` (a tone-mapped HDRI) or ``render`` (a
synthetic rendering: the Structured3D images of ``panoramas/``, whose notes say
``SYNTHETIC``); evaluations report each apart.
"""

from __future__ import annotations

import csv
import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

# Validation repositories of ``panoramas/``: 7 indoor and 2 outdoor panoramas.
VALIDATION_REPOS = frozenset(
    {
        "SunDaDenny/DuLa-Net",
        "zhigangjiang/LGT-Net",
        "sunset1995/HoHoNet",
        "mpetroff/pannellum",
        "kaustubh-sadekar/OmniCV-Lib",
    }
)
CAMERA_PLACES = {"multires-6th-floor": "multires-library"}  # two halls of one library
SOURCE_TYPES = ("camera", "hdri", "render")
HDRI_VALIDATION_MODULUS = 3  # an HDRI place is validation when its hash is 0 modulo this
SELECTION_MODULUS = 7  # a training group is in the selection fold when its hash is 1 modulo this


@dataclass(frozen=True)
class RealPanorama:
    """One row of a collection's SOURCES.tsv: the file, where it came from, indoor/outdoor,
    its licence, its split ``group`` and its ``source_type`` (``SOURCE_TYPES``)."""

    path: Path
    repo: str
    kind: str
    licence: str
    group: str
    source_type: str = "camera"


def place_of(file_name: str) -> str:
    """The place of an HDRI file ``<owner>__<repo>__<asset>.jpg``: the asset name's first word,
    lower case (CamelCase and snake_case split, digits and a ``_1k`` suffix dropped)."""
    asset = file_name.rsplit("__", 1)[-1].rsplit(".", 1)[0]
    asset = re.sub(r"_1k1?$", "", asset)
    asset = re.sub(r"(?<=[a-z])(?=[A-Z])", "_", asset).lower()
    return re.split(r"[_\d]+", asset)[0] or asset


def camera_place_of(file_name: str) -> str:
    """The place of a ``camera/`` file ``<owner>__<repo>__<asset>.jpg``: the asset name without
    a trailing ``-<digit>``, then ``CAMERA_PLACES``."""
    asset = re.sub(r"-\d+$", "", file_name.rsplit("__", 1)[-1].rsplit(".", 1)[0])
    return CAMERA_PLACES.get(asset, asset)


def group_hash(group: str) -> int:
    """The first 8 hex digits of the group name's SHA-256, as an integer."""
    return int(hashlib.sha256(group.encode()).hexdigest()[:8], 16)


def real_panoramas(*data_dirs: str | Path) -> list[RealPanorama]:
    """Every panorama listed in ``<data_dir>/SOURCES.tsv`` that exists on disk, for each folder."""
    found = []
    for data_dir in map(Path, data_dirs):
        with (data_dir / "SOURCES.tsv").open(newline="") as handle:
            rows = list(csv.DictReader(handle, delimiter="\t"))
        for row in rows:
            if "camera_or_render" in row:  # camera/: split by place
                repo, licence, source_type = row["repo"], row["repo_license"], "camera"
                group = "camera:" + camera_place_of(row["file"])
            elif "repo" in row:  # panoramas/: split by repository
                repo, licence, group = row["repo"], row["repo_license"], row["repo"]
                source_type = "render" if "SYNTHETIC" in row.get("notes", "") else "camera"
            else:  # hdri/: split by place
                repo, licence, source_type = row["source"], row["licence"], "hdri"
                group = "hdri:" + place_of(row["file"])
            path = data_dir / row["file"]
            found.append(RealPanorama(path, repo, row["kind"], licence, group, source_type))
    return [p for p in found if p.path.is_file()]


def is_validation(panorama: RealPanorama) -> bool:
    """The fixed split rule of this module's docstring."""
    if panorama.group.startswith(("hdri:", "camera:")):
        return group_hash(panorama.group) % HDRI_VALIDATION_MODULUS == 0
    return panorama.group in VALIDATION_REPOS


def split_real(panoramas: list[RealPanorama]) -> tuple[list[RealPanorama], list[RealPanorama]]:
    """(train, validation) by ``is_validation``."""
    train = [p for p in panoramas if not is_validation(p)]
    val = [p for p in panoramas if is_validation(p)]
    return train, val


def selection_fold(
    train: list[RealPanorama],
) -> tuple[list[RealPanorama], list[RealPanorama]]:
    """(fit, select): training panoramas split by group, for model selection without the
    validation split (``SELECTION_MODULUS``)."""
    select = [p for p in train if group_hash(p.group) % SELECTION_MODULUS == 1]
    return [p for p in train if p not in select], select


def from_camera_folder(panorama: RealPanorama) -> bool:
    """Whether ``panorama`` is one of ``camera/``'s photos (its group is a ``camera:`` place)."""
    return panorama.group.startswith("camera:")


def held_out_fold(train: list[RealPanorama]) -> list[RealPanorama]:
    """The training panoramas no model trains on: the selection fold (``selection_fold``),
    then ``camera/``'s photos of the training split outside it."""
    select = selection_fold(train)[1]
    return select + [p for p in train if from_camera_folder(p) and p not in select]


def training_folds(*folders: str | Path) -> dict[str, list[RealPanorama]]:
    """The training split of the real panoramas in ``folders``, by fold: ``fit`` and
    ``selection`` (``selection_fold``); the validation split is not returned."""
    train, _ = split_real(real_panoramas(*folders))
    return dict(zip(("fit", "selection"), selection_fold(train), strict=True))
