"""Photo Sphere XMP (Google's ``GPano`` namespace): read safely from a packet, and written.

Reading uses expat directly with every DTD refused, so no entity can be declared, expanded or
fetched (the billion laughs, external entities); a packet over ``MAX_XMP_BYTES`` is not parsed.
A property may be an attribute of any element (``GPano:ProjectionType="equirectangular"``) or
an element of its own (``<GPano:ProjectionType>equirectangular</GPano:ProjectionType>``).
Pose angles follow the specification (docs/conventions.md, Photo Sphere pose): heading degrees
clockwise from north, pitch degrees above the horizon, roll degrees with the horizon turning
counterclockwise in the image as it grows.
"""

from __future__ import annotations

import math
import xml.parsers.expat
from dataclasses import dataclass, fields

GPANO_NS = "http://ns.google.com/photos/1.0/panorama/"
XMP_NOTE_NS = "http://ns.adobe.com/xmp/note/"
RDF_NS = "http://www.w3.org/1999/02/22-rdf-syntax-ns#"
MAX_XMP_BYTES = 1 << 20
_SEPARATOR = "\x1f"  # between a name's namespace and its local part in expat's names


class XmpError(ValueError):
    """A packet that is not read: malformed, too large, or declaring a DTD."""


@dataclass(frozen=True)
class PhotoSphere:
    """The GPano properties of a file (None: absent). Pixels for the sizes; degrees for the
    angles, in the specification's conventions."""

    projection: str | None = None
    use_panorama_viewer: bool | None = None
    full_width: int | None = None
    full_height: int | None = None
    cropped_width: int | None = None
    cropped_height: int | None = None
    cropped_left: int | None = None
    cropped_top: int | None = None
    heading_deg: float | None = None
    pitch_deg: float | None = None
    roll_deg: float | None = None
    initial_heading_deg: float | None = None
    initial_pitch_deg: float | None = None
    initial_roll_deg: float | None = None
    initial_fov_deg: float | None = None

    @property
    def has_pose(self) -> bool:
        """Whether the file gives the camera's pitch and roll (the up vector)."""
        return self.pitch_deg is not None and self.roll_deg is not None

    @property
    def empty(self) -> bool:
        """Whether no property is set."""
        return all(getattr(self, f.name) is None for f in fields(self))


# GPano property -> (field, type)
_PROPERTIES = {
    "ProjectionType": ("projection", str),
    "UsePanoramaViewer": ("use_panorama_viewer", bool),
    "FullPanoWidthPixels": ("full_width", int),
    "FullPanoHeightPixels": ("full_height", int),
    "CroppedAreaImageWidthPixels": ("cropped_width", int),
    "CroppedAreaImageHeightPixels": ("cropped_height", int),
    "CroppedAreaLeftPixels": ("cropped_left", int),
    "CroppedAreaTopPixels": ("cropped_top", int),
    "PoseHeadingDegrees": ("heading_deg", float),
    "PosePitchDegrees": ("pitch_deg", float),
    "PoseRollDegrees": ("roll_deg", float),
    "InitialViewHeadingDegrees": ("initial_heading_deg", float),
    "InitialViewPitchDegrees": ("initial_pitch_deg", float),
    "InitialViewRollDegrees": ("initial_roll_deg", float),
    "InitialHorizontalFOVDegrees": ("initial_fov_deg", float),
}
_BY_FIELD = {name: (prop, kind) for prop, (name, kind) in _PROPERTIES.items()}


def _value(text: str, kind: type) -> object:
    text = text.strip()
    if kind is bool:
        if text.lower() not in ("true", "false", "1", "0"):
            raise XmpError(f"not a boolean: {text[:40]!r}")
        return text.lower() in ("true", "1")
    if kind is int:
        try:
            value = int(float(text))
        except ValueError as exc:
            raise XmpError(f"not a number: {text[:40]!r}") from exc
        if not 0 <= value <= 1 << 20:
            raise XmpError(f"a pixel count out of range: {value}")
        return value
    if kind is float:
        try:
            value = float(text)
        except ValueError as exc:
            raise XmpError(f"not a number: {text[:40]!r}") from exc
        if not math.isfinite(value):
            raise XmpError(f"not a finite angle: {text[:40]!r}")
        return value
    return text[:64]


@dataclass
class XmpProperties:
    """What ``read_packet`` found: the GPano properties and the GUID of an Extended XMP
    (``xmpNote:HasExtendedXMP``), if the packet names one."""

    gpano: dict[str, object]
    extended_guid: str | None = None


def read_packet(packet: bytes) -> XmpProperties:
    """The GPano properties of an XMP packet; ``XmpError`` for one that is malformed, over
    ``MAX_XMP_BYTES`` or declares a DTD."""
    wanted = {(GPANO_NS, local) for local in _PROPERTIES} | {(XMP_NOTE_NS, "HasExtendedXMP")}
    values = read_values(packet, wanted)
    found: dict[str, object] = {}
    for (namespace, local), texts in values.items():
        if namespace == GPANO_NS:
            field_name, kind = _PROPERTIES[local]
            for text in texts:  # each is checked; the last one counts
                found[field_name] = _value(text, kind)
    guid = values.get((XMP_NOTE_NS, "HasExtendedXMP"))
    return XmpProperties(found, guid[0].strip()[:32] if guid else None)


def read_values(packet: bytes, wanted: set[tuple[str, str]]) -> dict[tuple[str, str], list[str]]:
    """The texts of the ``wanted`` properties (namespace, local name) of an XMP packet, each
    written as an attribute of any element or as an element of its own, in document order;
    ``XmpError`` for a packet that is malformed, over ``MAX_XMP_BYTES`` or declares a DTD."""
    if len(packet) > MAX_XMP_BYTES:
        raise XmpError(f"XMP packet of {len(packet)} bytes, over {MAX_XMP_BYTES}")
    found: dict[tuple[str, str], list[str]] = {}
    open_property: list[tuple[str, str] | None] = []
    text: list[str] = []

    def refuse(*_args: object) -> None:
        raise XmpError("XMP with a DTD (entity declarations) is not read")

    def start(name: str, attributes: dict[str, str]) -> None:
        for key, value in attributes.items():
            namespace, _, local = key.rpartition(_SEPARATOR)
            if (namespace, local) in wanted:
                found.setdefault((namespace, local), []).append(value)
        namespace, _, local = name.rpartition(_SEPARATOR)
        open_property.append((namespace, local) if (namespace, local) in wanted else None)
        text.clear()

    def end(_name: str) -> None:
        key = open_property.pop()
        if key is not None:
            found.setdefault(key, []).append("".join(text))
        text.clear()

    parser = xml.parsers.expat.ParserCreate(namespace_separator=_SEPARATOR)
    parser.SetParamEntityParsing(xml.parsers.expat.XML_PARAM_ENTITY_PARSING_NEVER)
    parser.StartDoctypeDeclHandler = refuse
    parser.EntityDeclHandler = refuse
    parser.UnparsedEntityDeclHandler = refuse
    parser.ExternalEntityRefHandler = refuse
    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = text.append
    try:
        parser.Parse(packet, True)
    except xml.parsers.expat.ExpatError as exc:
        raise XmpError(f"malformed XMP: {exc}") from exc
    return found


def photo_sphere(properties: dict[str, object]) -> PhotoSphere | None:
    """The ``PhotoSphere`` of read properties (those of the main and the extended packet
    together), None where there are none."""
    sphere = PhotoSphere(**properties)
    return None if sphere.empty else sphere


def _format(value: object) -> str:
    if isinstance(value, bool):
        return "True" if value else "False"
    if isinstance(value, float):
        return f"{value:.6f}".rstrip("0").rstrip(".")
    return str(value)


def write_packet(sphere: PhotoSphere) -> bytes:
    """An XMP packet (UTF-8) holding the set properties of ``sphere`` as GPano attributes."""
    attributes = "".join(
        f'\n   GPano:{_BY_FIELD[f.name][0]}="{escape(_format(getattr(sphere, f.name)))}"'
        for f in fields(sphere)
        if getattr(sphere, f.name) is not None
    )
    return (
        '<?xpacket begin="\ufeff" id="W5M0MpCehiHzreSzNTczkc9d"?>\n'
        '<x:xmpmeta xmlns:x="adobe:ns:meta/">\n'
        f' <rdf:RDF xmlns:rdf="{RDF_NS}">\n'
        f'  <rdf:Description rdf:about="" xmlns:GPano="{GPANO_NS}"{attributes}/>\n'
        " </rdf:RDF>\n"
        "</x:xmpmeta>\n"
        '<?xpacket end="w"?>'
    ).encode()


def escape(text: str) -> str:
    """``text`` escaped for an XML attribute or element."""
    return text.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;")
