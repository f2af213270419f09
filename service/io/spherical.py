"""Spherical video metadata of MP4 and QuickTime files: read, and written after muxing.

Two forms, both in the video track (``service.io.mp4``):

- Spherical Video V2: ``st3d`` (the stereo mode) and ``sv3d`` (``svhd``: the software that
  wrote it; ``proj``: ``prhd``, the projection's pose, yaw, pitch and roll in 16.16 fixed
  point degrees, then ``equi``, ``cbmp`` or ``mshp``: the projection, an equirectangular one's
  bounds as 0.32 fixed-point shares of the frame cut from each edge) in its sample entry;
- Spherical Video V1: a ``uuid`` box (``V1_UUID``) in its ``trak`` holding XMP of the
  ``GSpherical`` namespace (``Spherical``, ``ProjectionType``, ``StereoMode`` ...).

V2 is read where both are present. ``write_spherical`` writes both, so that older and newer
players show the file as 360: a monoscopic equirectangular whole sphere, the pose given.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

from service.io import mp4, xmp
from service.io.mp4 import Box, Mp4Error

V1_UUID = bytes.fromhex("ffcc8263f8554a938814587a02521fdd")
GSPHERICAL_NS = "http://ns.google.com/videos/1.0/spherical/"
STEREO_MODES = {0: "mono", 1: "top-bottom", 2: "left-right", 3: "stereo-custom"}
PROJECTIONS = {"equi": "equirectangular", "cbmp": "cubemap", "mshp": "mesh"}
_FIXED_16 = 65536.0
_FIXED_32 = 4294967296.0
_V1_PROPERTIES = ("Spherical", "ProjectionType", "StereoMode", "StitchingSoftware")


@dataclass(frozen=True)
class SphericalVideo:
    """What a file says about its frames: ``projection`` (``equirectangular``, ``cubemap``,
    ``mesh`` or another name), ``stereo`` (``mono``, ``top-bottom``, ``left-right``,
    ``stereo-custom``), the projection's pose in degrees (V2's ``prhd``: yaw, pitch, roll),
    the equirectangular ``bounds`` (top, bottom, left, right: shares of the frame cut from
    each edge, 0 for the whole sphere), ``version`` (``v2`` or ``v1``) and ``software``."""

    projection: str = "equirectangular"
    stereo: str = "mono"
    yaw_deg: float = 0.0
    pitch_deg: float = 0.0
    roll_deg: float = 0.0
    bounds: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    version: str = "v2"
    software: str | None = None

    @property
    def whole_sphere(self) -> bool:
        """Whether the frames are one monoscopic equirectangular image of the whole sphere."""
        return (
            self.projection == "equirectangular" and self.stereo == "mono" and not any(self.bounds)
        )


def _full_box(data: bytes, size: int, name: str) -> bytes:
    """The content of a full box after its version and flags; ``Mp4Error`` if short."""
    if len(data) < 4 + size:
        raise Mp4Error(f"{name} is too short")
    return data[4:]


def _c_string(data: bytes) -> str:
    return data.split(b"\0", 1)[0].decode("utf-8", "replace")[:200]


def _read_v2(entry: Box) -> SphericalVideo | None:
    sv3d = entry.child("sv3d")
    if sv3d is None or sv3d.children is None:
        return None
    stereo = "mono"
    st3d = entry.child("st3d")
    if st3d is not None and st3d.children is None:
        mode = _full_box(st3d.data, 1, "st3d")[0]
        stereo = STEREO_MODES.get(mode, f"unknown ({mode})")
    svhd = sv3d.child("svhd")
    software = None if svhd is None else _c_string(_full_box(svhd.data, 0, "svhd"))
    proj = sv3d.child("proj")
    if proj is None or proj.children is None:
        raise Mp4Error("sv3d without proj")
    yaw = pitch = roll = 0.0
    prhd = proj.child("prhd")
    if prhd is not None:
        yaw, pitch, roll = (
            v / _FIXED_16 for v in struct.unpack_from(">3i", _full_box(prhd.data, 12, "prhd"))
        )
    kinds = [c for c in proj.children if c.type in PROJECTIONS]
    if not kinds:
        names = ", ".join(c.type for c in proj.children if c.type != "prhd") or "none"
        return SphericalVideo(f"unknown ({names})", stereo, yaw, pitch, roll, software=software)
    kind = kinds[0]
    bounds = (0.0, 0.0, 0.0, 0.0)
    if kind.type == "equi":
        raw = struct.unpack_from(">4I", _full_box(kind.data, 16, "equi"))
        bounds = tuple(v / _FIXED_32 for v in raw)
    return SphericalVideo(PROJECTIONS[kind.type], stereo, yaw, pitch, roll, bounds, "v2", software)


def _read_v1(trak: Box) -> SphericalVideo | None:
    box = next((c for c in trak.children or [] if c.type == "uuid" and c.usertype == V1_UUID), None)
    if box is None:
        return None
    try:
        values = xmp.read_values(box.data, {(GSPHERICAL_NS, p) for p in _V1_PROPERTIES})
    except xmp.XmpError as exc:
        raise Mp4Error(f"spherical XMP (V1): {exc}") from exc
    texts = {local: v[-1].strip() for (_, local), v in values.items()}
    if texts.get("Spherical", "").lower() != "true":
        return None
    stereo = texts.get("StereoMode", "mono").lower()[:40] or "mono"
    projection = texts.get("ProjectionType", "equirectangular").lower()[:40]
    return SphericalVideo(
        projection, stereo, version="v1", software=texts.get("StitchingSoftware", "")[:200] or None
    )


def read_spherical(path: str | Path) -> SphericalVideo | None:
    """The spherical metadata of an MP4 or QuickTime file's video track (V2, else V1), or
    None where it has none; ``Mp4Error`` for boxes that cannot be read."""
    trak = mp4.video_track(mp4.read_moov(path))
    if trak is None:
        return None
    for entry in mp4.sample_entries(trak):
        if entry.children is not None:
            found = _read_v2(entry)
            if found is not None:
                return found
    return _read_v1(trak)


def v2_boxes(meta: SphericalVideo) -> list[Box]:
    """``st3d`` and ``sv3d`` of a monoscopic equirectangular whole sphere, with ``meta``'s
    pose and software."""
    full = b"\0\0\0\0"  # version 0, flags 0
    st3d = mp4.leaf("st3d", full + bytes([0]))
    svhd = mp4.leaf("svhd", full + (meta.software or "").encode()[:200] + b"\0")
    pose = [round(a * _FIXED_16) for a in (meta.yaw_deg, meta.pitch_deg, meta.roll_deg)]
    prhd = mp4.leaf("prhd", full + struct.pack(">3i", *pose))
    equi = mp4.leaf("equi", full + struct.pack(">4I", 0, 0, 0, 0))
    proj = mp4.container("proj", [prhd, equi])
    return [st3d, mp4.container("sv3d", [svhd, proj])]


def v1_box(meta: SphericalVideo) -> Box:
    """The ``uuid`` box of Spherical Video V1 for a monoscopic equirectangular sphere."""
    software = xmp.escape(meta.software or "")
    packet = (
        '<?xml version="1.0"?>'
        '<rdf:SphericalVideo xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#" '
        f'xmlns:GSpherical="{GSPHERICAL_NS}">'
        "<GSpherical:Spherical>true</GSpherical:Spherical>"
        "<GSpherical:Stitched>true</GSpherical:Stitched>"
        f"<GSpherical:StitchingSoftware>{software}</GSpherical:StitchingSoftware>"
        "<GSpherical:ProjectionType>equirectangular</GSpherical:ProjectionType>"
        "<GSpherical:StereoMode>mono</GSpherical:StereoMode>"
        "</rdf:SphericalVideo>"
    )
    return mp4.leaf("uuid", packet.encode(), V1_UUID)


def write_spherical(source: str | Path, target: str | Path, meta: SphericalVideo) -> None:
    """``source`` (an MP4 or QuickTime file) written as ``target`` with ``meta`` in its
    video track, V2 and V1 (any spherical boxes it had replaced), ``moov`` before the media
    data (``mp4.write_moov``)."""
    moov = mp4.read_moov(source)
    trak = mp4.video_track(moov)
    if trak is None:
        raise Mp4Error("no video track to describe")
    entries = [e for e in mp4.sample_entries(trak) if e.children is not None]
    if not entries:
        raise Mp4Error("the video track has no sample entry")
    for entry in entries:
        kept = [c for c in entry.children or [] if c.type not in ("st3d", "sv3d")]
        entry.children = kept + v2_boxes(meta)
    kept = [c for c in trak.children or [] if not (c.type == "uuid" and c.usertype == V1_UUID)]
    trak.children = [*kept, v1_box(meta)]
    mp4.write_moov(source, target, moov)
