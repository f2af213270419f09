"""The real panoramas data set (``SOURCES.tsv``) and its train/validation split."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

# Validation repositories: 7 indoor and 2 outdoor panoramas, none shared with training.
VALIDATION_REPOS = frozenset(
    {
        "SunDaDenny/DuLa-Net",
        "zhigangjiang/LGT-Net",
        "sunset1995/HoHoNet",
        "mpetroff/pannellum",
        "kaustubh-sadekar/OmniCV-Lib",
    }
)


@dataclass(frozen=True)
class RealPanorama:
    """One row of the data set's SOURCES.tsv."""

    path: Path
    repo: str
    kind: str
    licence: str


def real_panoramas(data_dir: str | Path) -> list[RealPanorama]:
    """Every panorama listed in ``<data_dir>/SOURCES.tsv`` that exists on disk."""
    data_dir = Path(data_dir)
    with (data_dir / "SOURCES.tsv").open(newline="") as handle:
        rows = list(csv.DictReader(handle, delimiter="\t"))
    found = [
        RealPanorama(data_dir / row["file"], row["repo"], row["kind"], row["repo_license"])
        for row in rows
    ]
    return [p for p in found if p.path.is_file()]


def split_real(panoramas: list[RealPanorama]) -> tuple[list[RealPanorama], list[RealPanorama]]:
    """(train, validation), split by source repository (``VALIDATION_REPOS``)."""
    train = [p for p in panoramas if p.repo not in VALIDATION_REPOS]
    val = [p for p in panoramas if p.repo in VALIDATION_REPOS]
    return train, val
