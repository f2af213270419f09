"""Sets of pinhole views that cover the sphere, for perspective models on panoramas.

A ``ViewSet`` is a cube with overlap (6 views), the icosahedron's 20 tangent images, or the
80 of the icosahedron subdivided once; every view has the same field of view and size. Each
view is upright: its image up is the world's up projected into it (roll 0; a view straight
up or down turns about z), so that the side views of a gravity-aligned panorama look like the
level photographs perspective models are trained on. Views follow ``perspective``'s
convention (rotation columns: forward, left, up; pixel centres at integers).

What the views need, computed once per set and size and cached:

- ``cut_views``: the views of a panorama (bilinear; a panorama far denser than the views is
  area-shrunk first, so that no view aliases);
- ``overlaps``: pairs of view pixels that see the same direction (directions of a Fibonacci
  lattice inside two views at once), with bilinear sampling weights, for aligning the views;
- ``blend``: per-view values carried back onto an equirectangular grid, each view weighted by
  ``((1 - xi^2)(1 - eta^2))^2`` of its normalised image coordinates (falling smoothly to 0 at
  its border, so that no seam shows where a view ends).
"""

from __future__ import annotations

import functools
import itertools
import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np

from service.geometry import sphere
from service.geometry.perspective import perspective_focal, perspective_pixel_to_direction
from service.geometry.resample import pad_for_sampling, remap, resolve_threads
from service.io import pixels

VIEW_COUNTS = (6, 20, 80)
DEFAULT_FOV_DEG = {6: 110.0, 20: 90.0, 80: 55.0}
"""The field of view of each count's views where none is given: each view overlaps its
neighbours by about a third of its width."""
OVERLAP_POINTS = 10000  # Fibonacci directions over the sphere for the overlap samples
SAMPLE_MARGIN = 2.0  # pixels: overlap samples stay this far inside both views
PREFILTER_OVERSAMPLING = 1.5  # a panorama is shrunk to this many pixels per view pixel at most


def _icosahedron() -> tuple[np.ndarray, list[tuple[int, int, int]]]:
    """Unit vertices (12, 3) of an icosahedron with a vertex at each pole, and its 20 faces
    (vertex index triples)."""
    golden = (1.0 + math.sqrt(5.0)) / 2.0
    base = []
    for a, b in itertools.product((-1.0, 1.0), repeat=2):
        base += [(0.0, a, b * golden), (a, b * golden, 0.0), (b * golden, 0.0, a)]
    vertices = np.array(base) / math.hypot(1.0, golden)
    # turn vertex (0, 1, golden) onto +z: the tangent images then sit in rings about the horizon
    vertices = vertices @ sphere.align_rotation(vertices[base.index((0.0, 1.0, golden))]).T
    edge = np.min([np.linalg.norm(vertices[0] - v) for v in vertices[1:]])
    close = np.linalg.norm(vertices[:, None] - vertices[None], axis=-1) < edge * 1.01
    faces = [
        (i, j, k)
        for i, j, k in itertools.combinations(range(12), 3)
        if close[i, j] and close[j, k] and close[i, k]
    ]
    return vertices, faces


def view_forwards(count: int) -> np.ndarray:
    """The (count, 3) unit directions the views of a set look along: the cube's faces (6),
    the icosahedron's face centres (20), or those of its once-subdivided faces (80)."""
    if count == 6:
        return np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]])
    if count not in VIEW_COUNTS:
        raise ValueError(f"a view set has one of {VIEW_COUNTS} views. Got {count}.")
    vertices, faces = _icosahedron()
    triangles = [vertices[list(face)] for face in faces]
    if count == 80:
        subdivided = []
        for a, b, c in triangles:
            ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
            subdivided += [(a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca)]
        triangles = [np.array(t) for t in subdivided]
    centres = np.array([t.mean(axis=0) for t in triangles])
    return centres / np.linalg.norm(centres, axis=1, keepdims=True)


def upright_rotation(forward: np.ndarray) -> np.ndarray:
    """The rotation (columns forward, left, up) of an upright view looking along ``forward``:
    left is horizontal, up the world's up projected (for a view straight up or down, left is
    +y)."""
    f = sphere.as_unit_vector(forward)
    left = np.cross(sphere.UP, f)
    if np.linalg.norm(left) < 1e-9:
        left = np.array([0.0, 1.0, 0.0])
    left /= np.linalg.norm(left)
    return np.stack([f, left, np.cross(f, left)], axis=1)


@dataclass(frozen=True)
class ViewSet:
    """``count`` upright views (``VIEW_COUNTS``) of horizontal field of view ``fov_deg``,
    ``height`` x ``width`` pixels each."""

    count: int
    fov_deg: float
    height: int
    width: int

    def __post_init__(self) -> None:
        if self.count not in VIEW_COUNTS:
            raise ValueError(f"a view set has one of {VIEW_COUNTS} views. Got {self.count}.")
        if not 0.0 < self.fov_deg < 180.0 or self.height < 2 or self.width < 2:
            raise ValueError(
                f"views need a field of view in (0, 180) degrees and at least 2 x 2 pixels. "
                f"Got {self.fov_deg} degrees, {self.width} x {self.height}."
            )

    @functools.cached_property
    def rotations(self) -> np.ndarray:
        """(count, 3, 3): each view's rotation (``perspective_pixel_to_direction``)."""
        return np.stack([upright_rotation(f) for f in view_forwards(self.count)])

    @property
    def focal(self) -> float:
        """Focal length in pixels (``perspective_focal``)."""
        return perspective_focal(self.width, self.fov_deg)

    @functools.cached_property
    def directions(self) -> np.ndarray:
        """(count, height, width, 3) float32 unit directions of every view pixel, in the
        panorama's frame (read-only)."""
        rows, cols = np.mgrid[0 : self.height, 0 : self.width]
        out = np.stack(
            [
                perspective_pixel_to_direction(cols, rows, r, self.fov_deg, self.width, self.height)
                for r in self.rotations
            ]
        ).astype(np.float32)
        out.flags.writeable = False
        return out

    @functools.cached_property
    def ray_cosines(self) -> np.ndarray:
        """(height, width) float32: the cosine between each pixel's ray and the optical axis,
        the same in every view (planar depth = distance along the ray x cosine)."""
        rows, cols = np.mgrid[0 : self.height, 0 : self.width]
        du, dv = cols - (self.width - 1) / 2.0, rows - (self.height - 1) / 2.0
        out = (self.focal / np.sqrt(self.focal**2 + du**2 + dv**2)).astype(np.float32)
        out.flags.writeable = False
        return out

    def project(self, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixel (column, row) of unit ``directions`` (M, 3) in every view, float64 (count, M)
        each, and whether each lies in front of the view."""
        return self.pixel_of(np.einsum("kji,mj->kmi", self.rotations, directions))

    def pixel_of(self, local: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixel (column, row) of directions (..., 3) given in a view's own frame (forward,
        left, up), and whether each lies in front of it."""
        ahead = local[..., 0] > 1e-6
        forward = np.where(ahead, local[..., 0], 1.0)
        u = (self.width - 1) / 2.0 - self.focal * local[..., 1] / forward
        r = (self.height - 1) / 2.0 - self.focal * local[..., 2] / forward
        return u, r, ahead

    def inside(self, u: np.ndarray, r: np.ndarray, ahead: np.ndarray, margin: float) -> np.ndarray:
        """Whether pixels (``u``, ``r``) of ``project`` lie ``margin`` pixels inside a view."""
        return (
            ahead
            & (u >= margin)
            & (u <= self.width - 1 - margin)
            & (r >= margin)
            & (r <= self.height - 1 - margin)
        )

    @functools.cached_property
    def feather_weights(self) -> np.ndarray:
        """(height, width) float32: ``feather`` at every pixel of a view (read-only)."""
        rows, cols = np.mgrid[0 : self.height, 0 : self.width]
        out = self.feather(cols, rows).astype(np.float32)
        out.flags.writeable = False
        return out

    def feather(self, u: np.ndarray, r: np.ndarray) -> np.ndarray:
        """The blending weight of view pixels (``u``, ``r``): ((1 - xi^2)(1 - eta^2))^2 of
        the normalised coordinates xi, eta (-1 and 1 at the image's edges), 0 outside."""
        xi = (u - (self.width - 1) / 2.0) / (self.width / 2.0)
        eta = (r - (self.height - 1) / 2.0) / (self.height / 2.0)
        weight = np.clip(1.0 - xi * xi, 0.0, None) * np.clip(1.0 - eta * eta, 0.0, None)
        return weight * weight


def prefilter_width(views: ViewSet) -> int:
    """The widest panorama ``cut_views`` samples directly: ``PREFILTER_OVERSAMPLING`` pixels
    per view pixel at the views' centres (an even width)."""
    return 2 * math.ceil(math.pi * views.focal * PREFILTER_OVERSAMPLING)


@functools.lru_cache(maxsize=8)
def cut_maps(views: ViewSet, panorama_hw: tuple[int, int]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Fixed-point ``cv2.remap`` maps of every view in a panorama of ``panorama_hw`` padded by
    one pixel (``pad_for_sampling``)."""
    height, width = panorama_hw
    lon, lat = sphere.direction_to_lonlat(views.directions)
    u, r = sphere.lonlat_to_pixel(lon, lat, width, height)
    return [
        cv2.convertMaps((u[k] + 1).astype(np.float32), (r[k] + 1).astype(np.float32), cv2.CV_16SC2)
        for k in range(views.count)
    ]


def cut_views(image: np.ndarray, views: ViewSet, threads: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """The views (count, height, width[, C]) of an equirectangular ``image`` (bilinear, same
    dtype), and the panorama they were cut from: the image, or the image area-shrunk to
    ``prefilter_width`` where it is wider. ``threads``: views cut at once (0: all cores)."""
    if image.shape[1] > prefilter_width(views):
        width = prefilter_width(views)
        image = pixels.resize_image(image, (width // 2, width))
    padded = pad_for_sampling(image, 1)
    maps = cut_maps(views, image.shape[:2])
    out = np.empty((views.count, views.height, views.width, *image.shape[2:]), image.dtype)

    def cut(k: int) -> None:
        out[k] = remap(padded, maps[k], cv2.INTER_LINEAR).reshape(out.shape[1:])

    threads = resolve_threads(threads)
    if threads > 1:
        with ThreadPoolExecutor(threads, thread_name_prefix="upright360-cut") as pool:
            list(pool.map(cut, range(views.count)))
    else:
        for k in range(views.count):
            cut(k)
    return out, image


@dataclass(frozen=True)
class Overlaps:
    """Pairs of view pixels that see one direction: row ``n`` of each array is a sample seen
    by view ``first[n]`` and view ``second[n]``; ``first_index`` (n, 4) are flat indices into
    a (count, height, width) stack of the four pixels around it in the first view, with
    bilinear ``first_weight`` (n, 4) (likewise ``second_*``); ``directions`` (n, 3)."""

    first: np.ndarray
    second: np.ndarray
    first_index: np.ndarray
    first_weight: np.ndarray
    second_index: np.ndarray
    second_weight: np.ndarray
    directions: np.ndarray

    @property
    def pairs(self) -> int:
        """How many pairs of views overlap."""
        return len(set(zip(self.first.tolist(), self.second.tolist(), strict=True)))


def _bilinear(views: ViewSet, k: np.ndarray, u: np.ndarray, r: np.ndarray):
    """Flat indices (n, 4) and weights (n, 4) of the pixels around (``u``, ``r``) in views
    ``k`` of a (count, height, width) stack."""
    u0 = np.clip(np.floor(u).astype(np.int64), 0, views.width - 2)
    r0 = np.clip(np.floor(r).astype(np.int64), 0, views.height - 2)
    fu, fr = u - u0, r - r0
    base = (k * views.height + r0) * views.width + u0
    index = np.stack([base, base + 1, base + views.width, base + views.width + 1], axis=1)
    weight = np.stack([(1 - fu) * (1 - fr), fu * (1 - fr), (1 - fu) * fr, fu * fr], axis=1)
    return index, weight.astype(np.float32)


@functools.lru_cache(maxsize=8)
def overlaps(views: ViewSet, points: int = OVERLAP_POINTS) -> Overlaps:
    """The overlap samples of a view set (``Overlaps``): every pair of views that both hold
    one of ``points`` Fibonacci directions ``SAMPLE_MARGIN`` pixels inside."""
    directions = sphere.fibonacci_upright_vectors(points)
    u, r, ahead = views.project(directions)
    inside = views.inside(u, r, ahead, SAMPLE_MARGIN)
    rows: list[tuple[np.ndarray, ...]] = []
    for i, j in itertools.combinations(range(views.count), 2):
        both = np.flatnonzero(inside[i] & inside[j])
        if both.size:
            rows.append((np.full(both.size, i), np.full(both.size, j), both))
    first, second, point = (np.concatenate(column) for column in zip(*rows, strict=True))
    first_index, first_weight = _bilinear(views, first, u[first, point], r[first, point])
    second_index, second_weight = _bilinear(views, second, u[second, point], r[second, point])
    return Overlaps(
        first,
        second,
        first_index,
        first_weight,
        second_index,
        second_weight,
        directions[point].astype(np.float32),
    )


@dataclass(frozen=True)
class Tile:
    """Where one view lands in a band of rows of an equirectangular grid: view ``view``,
    output ``rows`` and the columns ``start`` to ``start + count`` (wrapping past the seam),
    and the fixed-point ``cv2.remap`` maps of the view pixel each reads (``map_whole``:
    integer parts, ``map_fraction``: the 1/32 pixel fractions); pixels beyond the view read
    outside it (weight 0)."""

    view: int
    rows: slice
    start: int
    count: int
    map_whole: np.ndarray
    map_fraction: np.ndarray


TILE_ROWS = 32  # output rows per tile: a view's columns are found band by band


@functools.lru_cache(maxsize=2)
def tiles(views: ViewSet, out_hw: tuple[int, int]) -> tuple[Tile, ...]:
    """Each view's ``Tile`` s on an ``out_hw`` equirectangular grid, in bands of
    ``TILE_ROWS`` rows (a band's tiles hold only the columns the view reaches in it)."""
    height, width = out_hw
    lat, lon = sphere.latitudes(height), sphere.longitudes(width)
    directions = sphere.equirect_directions(height, width)
    # a pixel can be in a view only within its half diagonal of the view's axis
    half_diagonal = math.atan(math.hypot(views.width, views.height) / (2.0 * views.focal))
    out = []
    for k, rotation in enumerate(views.rotations):
        near = directions @ rotation[:, 0] >= math.cos(half_diagonal) - 1e-3
        for top in range(0, height, TILE_ROWS):
            band = near[top : top + TILE_ROWS]
            if not band.any():
                continue
            d = sphere.lonlat_to_direction(*np.meshgrid(lon, lat[top : top + len(band)]))
            u, r, ahead = views.pixel_of(d @ rotation)  # each direction in the view's frame
            inside = views.inside(u, r, ahead, -0.5)
            if not inside.any():
                continue
            start, count = _column_window(inside.any(axis=0))
            columns = (start + np.arange(count)) % width
            u, r, ahead = u[:, columns], r[:, columns], ahead[:, columns]
            # what lies beyond the view reads outside it, where the weights are 0
            u = np.where(ahead, np.clip(u, -2.0, views.width + 1.0), -2.0)
            r = np.where(ahead, np.clip(r, -2.0, views.height + 1.0), -2.0)
            whole, fraction = cv2.convertMaps(
                u.astype(np.float32), r.astype(np.float32), cv2.CV_16SC2
            )
            rows = slice(top, top + len(band))
            out.append(Tile(k, rows, start, count, whole, fraction))
    return tuple(out)


def _column_window(used: np.ndarray) -> tuple[int, int]:
    """(start, count): the shortest run of columns, wrapping around, that holds every True of
    ``used``."""
    width = len(used)
    if used.all() or not used.any():
        return 0, width
    free = np.concatenate([~used, ~used])  # doubled, so that a run of free columns may wrap
    edges = np.diff(np.concatenate([[0], free.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    lengths = np.minimum(ends - starts, width)
    longest = int(np.argmax(lengths))
    return int(ends[longest]) % width, width - int(lengths[longest])


def blend(
    values: np.ndarray,
    views: ViewSet,
    out_hw: tuple[int, int],
    confidence: np.ndarray | None = None,
    threads: int = 1,
) -> np.ndarray:
    """The views' ``values`` (count, height, width) float32 (0 = invalid), blended onto an
    ``out_hw`` equirectangular grid (module docstring); ``confidence`` (the same shape) scales
    each pixel's weight. 0 where no view has a valid value. ``threads``: bands of output rows
    at once (0: all cores).

    Each view's weighted values and weights are resampled together, bilinear (a normalised
    convolution: an invalid pixel, weight 0, never bleeds into its neighbours)."""
    height, width = out_hw
    weighted = []
    for k, value in enumerate(values):
        weight = views.feather_weights * (value > 0)
        if confidence is not None:
            weight = weight * np.maximum(confidence[k], 0.0)
        weighted.append(cv2.merge([weight * value, weight]).astype(np.float32))
    total = np.zeros((height, 2 * width, 2), np.float32)
    by_band: dict[int, list[Tile]] = {}
    for tile in tiles(views, (height, width)):
        by_band.setdefault(tile.rows.start, []).append(tile)

    def fill(band_tiles: list[Tile]) -> None:
        for tile in band_tiles:
            total[tile.rows, tile.start : tile.start + tile.count] += cv2.remap(
                weighted[tile.view],
                tile.map_whole,
                tile.map_fraction,
                cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_CONSTANT,
            )

    groups = list(by_band.values())
    threads = min(resolve_threads(threads), len(groups))
    if threads > 1:
        with ThreadPoolExecutor(threads, thread_name_prefix="upright360-blend") as pool:
            parts = [list(itertools.chain(*groups[t::threads])) for t in range(threads)]
            list(pool.map(fill, parts))
    else:
        fill(list(itertools.chain(*groups)))
    total = total[:, :width] + total[:, width:]
    mass = total[..., 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(mass > 0, total[..., 0] / mass, np.float32(0.0)).astype(np.float32)


def view_borders(
    views: ViewSet, out_hw: tuple[int, int], band: int = 1, margin: int = 4
) -> tuple[np.ndarray, np.ndarray]:
    """Where the views end on an ``out_hw`` equirectangular grid, (H, W) bool each: pixels
    within ``band`` pixels of the edge of any view's footprint, and pixels at least
    ``margin`` pixels from every such edge (inside the views)."""
    height, width = out_hw
    edges = np.zeros((height, width), bool)
    for k in range(views.count):
        footprint = np.zeros((height, 2 * width), np.uint8)
        for tile in tiles(views, out_hw):
            if tile.view == k:
                u, r = cv2.convertMaps(tile.map_whole, tile.map_fraction, cv2.CV_32FC1)
                inside = views.inside(u, r, np.ones(u.shape, bool), -0.5)
                footprint[tile.rows, tile.start : tile.start + tile.count] |= inside
        footprint = footprint[:, :width] | footprint[:, width:]
        padded = np.pad(footprint, 1, mode="wrap")  # columns wrap; rows past a pole: rare
        inner = cv2.erode(padded, np.ones((3, 3), np.uint8))[1:-1, 1:-1]
        edges |= (footprint > 0) & (inner == 0)

    def reach(radius: int) -> np.ndarray:
        grown = cv2.dilate(
            np.pad(edges.astype(np.uint8), radius, mode="wrap"),
            np.ones((2 * radius + 1, 2 * radius + 1), np.uint8),
        )
        return grown[radius:-radius, radius:-radius].astype(bool)

    return reach(band), ~reach(margin)
