"""MP4 and QuickTime boxes (ISO/IEC 14496-12): a file's ``moov`` read as a tree, changed, and
written back without touching a byte of the media data.

A box is a big-endian 32-bit size and a four-character type; size 1 means a 64-bit size
follows, size 0 that the box runs to the end of the file; a ``uuid`` box carries a 16-byte
user type after its header. Only the boxes on the way to a video track's sample entries are
parsed into children (``CONTAINERS``; ``stsd``, whose 8 bytes of version, flags and count come
first; a video track's sample entries, whose ``VISUAL_ENTRY_FIELDS`` bytes of fields come
first); every other box is kept as its bytes. Reading never trusts a size: a box must fit
inside its parent, the tree is at most ``MAX_DEPTH`` deep and ``moov`` at most
``MAX_MOOV_BYTES``; ``Mp4Error`` says what is wrong.

``write_moov`` writes a file again with a new ``moov`` right after its ``ftyp``, before the
media data (a "fast start" file, which plays while it downloads): every chunk offset
(``stco``, ``co64``) is moved to where its bytes now lie, and the other boxes are copied as
they are, in blocks.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

MAX_MOOV_BYTES = 256 << 20
MAX_DEPTH = 12
CONTAINERS = frozenset({"moov", "trak", "mdia", "minf", "stbl", "sv3d", "proj", "edts", "dinf"})
VISUAL_ENTRY_FIELDS = 78  # a VisualSampleEntry's fields before its boxes
STSD_FIELDS = 8  # version, flags and entry_count
_COPY_BLOCK = 8 << 20


class Mp4Error(ValueError):
    """A file whose boxes cannot be read (or written back) as MP4 or QuickTime."""


@dataclass
class Box:
    """One box: its ``type``; ``data``, the bytes after its header (a leaf), or ``prefix``
    (the fields before its boxes), ``children`` and ``suffix`` (bytes after them too short to
    be a box, such as QuickTime's 4-byte terminator); ``usertype``: a ``uuid`` box's 16 bytes."""

    type: str
    data: bytes = b""
    children: list[Box] | None = None
    prefix: bytes = b""
    suffix: bytes = b""
    usertype: bytes | None = None

    def child(self, kind: str) -> Box | None:
        """The first child of type ``kind``, or None."""
        return next((c for c in self.children or [] if c.type == kind), None)

    def path(self, *kinds: str) -> Box | None:
        """The box reached through the first child of each of ``kinds`` in turn, or None."""
        box: Box | None = self
        for kind in kinds:
            box = None if box is None else box.child(kind)
        return box

    def to_bytes(self) -> bytes:
        """The box as it is written: its header (a 64-bit size where needed) and content."""
        if self.children is None:
            content = self.data
        else:
            content = self.prefix + b"".join(c.to_bytes() for c in self.children) + self.suffix
        kind = self.type.encode("latin-1")
        extra = self.usertype or b""
        size = 8 + len(extra) + len(content)
        if size > 0xFFFFFFFF:
            return struct.pack(">I4sQ", 1, kind, size + 8) + extra + content
        return struct.pack(">I4s", size, kind) + extra + content


def leaf(kind: str, data: bytes, usertype: bytes | None = None) -> Box:
    """A box of bytes."""
    return Box(kind, data, usertype=usertype)


def container(kind: str, children: list[Box]) -> Box:
    """A box of boxes."""
    return Box(kind, children=children)


@dataclass(frozen=True)
class TopBox:
    """A top-level box of a file: its type, the offset of its header and its size in bytes."""

    type: str
    offset: int
    size: int


def _header(data: bytes, at: int) -> tuple[str, int, int]:
    """(type, header bytes, total size) of the box at ``at``, which must fit in ``data``."""
    if len(data) - at < 8:
        raise Mp4Error(f"a box header at byte {at} is cut off")
    size, kind = struct.unpack_from(">I4s", data, at)
    header = 8
    if size == 1:
        if len(data) - at < 16:
            raise Mp4Error(f"a 64-bit box size at byte {at} is cut off")
        (size,) = struct.unpack_from(">Q", data, at + 8)
        header = 16
    elif size == 0:
        size = len(data) - at
    if size < header or at + size > len(data):
        raise Mp4Error(f"box {kind!r} at byte {at} claims {size} bytes, beyond its parent")
    return kind.decode("latin-1"), header, size


def parse_boxes(
    data: bytes, depth: int = 0, video: bool = False, entries: bool = False
) -> tuple[list[Box], bytes]:
    """The boxes of ``data`` and the bytes after them too short to be one. ``video``: inside
    a video track; ``entries``: ``data`` holds a video track's sample entries."""
    if depth > MAX_DEPTH:
        raise Mp4Error(f"boxes nested deeper than {MAX_DEPTH}")
    boxes, at = [], 0
    while len(data) - at >= 8:
        kind, header, size = _header(data, at)
        content = data[at + header : at + size]
        usertype = None
        if kind == "uuid":
            if len(content) < 16:
                raise Mp4Error("a uuid box without its user type")
            usertype, content = content[:16], content[16:]
        boxes.append(_parse_box(kind, content, usertype, depth, video, entries))
        at += size
    return boxes, data[at:]


def _parse_box(
    kind: str, content: bytes, usertype: bytes | None, depth: int, video: bool, entry: bool
) -> Box:
    if entry:
        if len(content) < VISUAL_ENTRY_FIELDS:
            raise Mp4Error(f"visual sample entry {kind!r} is too short")
        children, suffix = parse_boxes(content[VISUAL_ENTRY_FIELDS:], depth + 1)
        return Box(kind, children=children, prefix=content[:VISUAL_ENTRY_FIELDS], suffix=suffix)
    if kind == "stsd":
        if len(content) < STSD_FIELDS:
            raise Mp4Error("stsd is too short")
        children, suffix = parse_boxes(content[STSD_FIELDS:], depth + 1, video, entries=video)
        return Box(kind, children=children, prefix=content[:STSD_FIELDS], suffix=suffix)
    if kind in CONTAINERS:
        children, suffix = parse_boxes(content, depth + 1, video)
        box = Box(kind, children=children, suffix=suffix, usertype=usertype)
        if kind == "trak" and not video and handler(box) == "vide":
            children, suffix = parse_boxes(content, depth + 1, video=True)
            box = Box(kind, children=children, suffix=suffix, usertype=usertype)
        return box
    return Box(kind, bytes(content), usertype=usertype)


def handler(trak: Box) -> str | None:
    """A track's handler type (``vide``, ``soun`` ...; ``mdia/hdlr``), or None."""
    hdlr = trak.path("mdia", "hdlr")
    if hdlr is None or hdlr.children is not None or len(hdlr.data) < 12:
        return None
    return hdlr.data[8:12].decode("latin-1")


def top_boxes(handle: BinaryIO) -> list[TopBox]:
    """The top-level boxes of an open file, read by their headers only."""
    end = os.fstat(handle.fileno()).st_size
    found, at = [], 0
    while end - at >= 8:
        handle.seek(at)
        head = handle.read(16)
        size, kind = struct.unpack_from(">I4s", head)
        if size == 1:
            if len(head) < 16:
                raise Mp4Error(f"a 64-bit box size at byte {at} is cut off")
            (size,) = struct.unpack_from(">Q", head, 8)
        elif size == 0:
            size = end - at
        name = kind.decode("latin-1")
        if size < 8 or at + size > end:
            raise Mp4Error(f"top-level box {name!r} at byte {at} runs past the end of the file")
        found.append(TopBox(name, at, size))
        at += size
    return found


def read_moov(path: str | Path) -> Box:
    """A file's ``moov`` as a tree; ``Mp4Error`` where the file has no readable ``moov``."""
    with open(path, "rb") as handle:
        moov = next((b for b in top_boxes(handle) if b.type == "moov"), None)
        if moov is None:
            raise Mp4Error("no moov box: not an MP4 or QuickTime file, or cut off")
        if moov.size > MAX_MOOV_BYTES:
            raise Mp4Error(f"moov of {moov.size} bytes, over {MAX_MOOV_BYTES}")
        handle.seek(moov.offset)
        data = handle.read(moov.size)
    _, header, size = _header(data, 0)
    children, suffix = parse_boxes(data[header:size], 1)
    return Box("moov", children=children, suffix=suffix)


def video_track(moov: Box) -> Box | None:
    """The first ``trak`` whose handler is ``vide``, or None."""
    return next((t for t in moov.children or [] if t.type == "trak" and handler(t) == "vide"), None)


def sample_entries(trak: Box) -> list[Box]:
    """A track's sample entries (the children of ``mdia/minf/stbl/stsd``)."""
    stsd = trak.path("mdia", "minf", "stbl", "stsd")
    return [] if stsd is None else list(stsd.children or [])


def write_moov(source: str | Path, target: str | Path, moov: Box) -> None:
    """Write ``source`` again as ``target`` with ``moov`` in place of its own, right after
    its ``ftyp``, and every chunk offset moved to match; ``target`` is written through
    ``<target>.partial`` and a rename."""
    target = Path(target)
    partial = target.with_name(target.name + ".partial")
    with open(source, "rb") as src:
        tops = top_boxes(src)
        first = [b for b in tops if b.type == "ftyp"]
        rest = [b for b in tops if b.type not in ("ftyp", "moov")]
        placed = _relocated(moov, first, rest)
        with open(partial, "wb") as out:
            for box in first:
                _copy(src, out, box)
            out.write(placed)
            for box in rest:
                _copy(src, out, box)
    os.replace(partial, target)


def _relocated(moov: Box, first: list[TopBox], rest: list[TopBox]) -> bytes:
    """The bytes of ``moov`` with its chunk offsets moved to where the boxes of ``rest`` lie
    after ``first`` and the moov itself. An stco whose offsets outgrow 32 bits becomes a co64,
    which grows the moov and moves the media again: repeated until the size settles."""
    head = sum(b.size for b in first)
    size = len(moov.to_bytes())
    for _ in range(3):
        starts, at = [], head + size
        for box in rest:
            starts.append((box.offset, box.offset + box.size, at))
            at += box.size
        moved = _copy_tree(moov)
        _move_offsets(moved, starts)
        data = moved.to_bytes()
        if len(data) == size:
            return data
        size = len(data)
    raise Mp4Error("chunk offsets do not settle")


def _move_offsets(box: Box, starts: list[tuple[int, int, int]]) -> None:
    """Move every chunk offset below ``box`` from the old box that holds it (``starts``:
    old start, old end, new start) to the new place of those bytes."""
    for child in box.children or []:
        if child.children is not None:
            _move_offsets(child, starts)
            continue
        if child.type not in ("stco", "co64"):
            continue
        wide = child.type == "co64"
        if len(child.data) < 8:
            raise Mp4Error(f"{child.type} is too short")
        (count,) = struct.unpack_from(">I", child.data, 4)
        if len(child.data) < 8 + count * (8 if wide else 4):
            raise Mp4Error(f"{child.type} lists more offsets than it holds")
        offsets = struct.unpack_from(f">{count}{'Q' if wide else 'I'}", child.data, 8)
        moved = [_new_offset(o, starts) for o in offsets]
        if wide or (moved and max(moved) > 0xFFFFFFFF):
            child.type, code = "co64", "Q"
        else:
            code = "I"
        child.data = child.data[:8] + struct.pack(f">{count}{code}", *moved)


def _new_offset(offset: int, starts: list[tuple[int, int, int]]) -> int:
    for old_start, old_end, new_start in starts:
        if old_start <= offset < old_end:
            return offset - old_start + new_start
    raise Mp4Error(f"a chunk offset ({offset}) points outside the media boxes")


def _copy_tree(box: Box) -> Box:
    children = None if box.children is None else [_copy_tree(c) for c in box.children]
    return Box(box.type, box.data, children, box.prefix, box.suffix, box.usertype)


def _copy(src: BinaryIO, out: BinaryIO, box: TopBox) -> None:
    src.seek(box.offset)
    left = box.size
    while left > 0:
        block = src.read(min(_COPY_BLOCK, left))
        if not block:
            raise Mp4Error("the file ends inside a box")
        out.write(block)
        left -= len(block)
