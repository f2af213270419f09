"""The up vector of a 360 video in time: frame to frame rotations, key-frame answers, one
robust track on the sphere, and the track as files.

1. **Motion** (``MotionChain``): each frame is linked to the last one of the chain by the
   rotation the visual gyroscope finds (``geometry.motion.FrameTracker``). A frame that does
   not link (replaced, upside down, blank) is left out and bridged: when a later frame links
   again within ``max_gap`` frames, the frames between are *skipped*, their rotation
   interpolated. Where frames keep failing, the chain ends: frames that link among themselves
   for more than ``max_gap`` frames take over as a new chain (a cut), and frames that link
   to nothing are *untracked* (their rotation unknown, taken as none). A *segment* is one
   chain's run of frames, or one run of untracked frames.
2. **Key frames** (``KeySchedule``): the upright estimate runs every ``key_interval`` frames,
   and sooner where the camera has turned ``key_motion_deg`` since the last one, where a
   frame first fails to link, and where a new chain takes over.
3. **The track** (``fuse``): each answer u_k at frame k is carried back to its segment's
   first frame, w_k = G_k^T u_k (G_k: the chained rotation to frame k), where the world's up
   would be the same for every frame if the gyroscope did not drift. At each key frame the
   robust mean (``geometry.motion.robust_mean``, Cauchy on the geodesic angle) of the w
   around it, weighted by each answer's ``weight`` (its calibrated confidence; 0 where it
   abstained) and a Gaussian in time of ``smoothing_s``, gives the smoothed up vector; a
   flipped answer, or one off by tens of degrees, weighs almost nothing. Between key frames
   the smoothed vectors are interpolated along great circles (``slerp``), and each frame's up
   vector is v_t = G_t w(t): the gyroscope follows the wobble, the answers fix the drift.
   In untracked segments G is the identity and the answers are smoothed as they are, over
   ``untracked_smoothing_s``. A segment without a usable answer is left as it is.

Each frame is then levelled by Q(v_t) (``sphere.align_rotation``): the smallest rotation,
which leaves the camera's heading as it was (levelling, not stabilisation).

A known track (an IMU's, or one written here) replaces all of this (``KnownTrack``): a CSV
with a header naming ``frame`` or ``time_s`` and ``x, y, z`` (or ``pitch_deg, roll_deg``),
interpolated on the sphere at each frame's time.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field

import numpy as np

from service.errors import InputError
from service.geometry import motion, sphere
from service.geometry.motion import FrameLink, FrameTracker


@dataclass(frozen=True)
class TrackSettings:
    """The track's parameters (module docstring), chosen on synthetic and training-split
    videos (``upright360 eval-video``, docs/results.md)."""

    key_interval: int = 20
    key_motion_deg: float = 30.0
    min_key_spacing: int = 3
    smoothing_s: float = 0.5
    untracked_smoothing_s: float = 0.2
    robust_deg: float = 2.0
    outlier_deg: float = 10.0
    max_gap: int = 3
    use_motion: bool = True


@dataclass
class Answer:
    """An upright estimate at a key frame: ``frame``, the unit ``vector``, its ``weight`` in
    the track, the estimate's ``confidence`` (None where it has none), whether it
    ``abstained`` or is ``flipped_suspect``; filled by ``fuse``: ``residual_deg`` (its angle
    to the track) and ``rejected`` (farther than ``outlier_deg``, or not used)."""

    frame: int
    vector: np.ndarray
    weight: float
    confidence: float | None = None
    abstained: bool = False
    flipped_suspect: bool = False
    residual_deg: float | None = None
    rejected: bool = False


def answer_weight(confidence: float | None, abstained: bool) -> float:
    """An answer's weight in the track: its calibrated confidence (0.5 without one), 0 where
    it abstained."""
    if abstained:
        return 0.0
    return 0.5 if confidence is None else float(min(max(confidence, 0.0), 1.0))


@dataclass
class _Link:
    frame: int
    padded: np.ndarray
    points: np.ndarray
    chain: int


@dataclass
class Motion:
    """The chained motion of a video's frames: ``rotations`` (N, 3, 3), each frame's G from
    its segment's first frame (the identity where untracked); ``segments`` (N,) ids from 0 in
    order; ``tracked`` (N,): in a chain's segment; ``skipped`` (N,): bridged over."""

    rotations: np.ndarray
    segments: np.ndarray
    tracked: np.ndarray
    skipped: np.ndarray


class MotionChain:
    """Frame-to-frame rotations chained as frames arrive (``add``), segments at the end
    (``finish``); the module docstring says how. ``tracker`` None: no gyroscope, every frame
    untracked."""

    def __init__(self, tracker: FrameTracker | None, max_gap: int = 3) -> None:
        self.tracker = tracker
        self.max_gap = max_gap
        self._rotations: list[np.ndarray] = []
        self._chains: list[int] = []
        self._skipped: list[bool] = []
        self._main: set[int] = set()
        self._lengths: dict[int, int] = {}  # frames per chain
        self._anchor: _Link | None = None
        self._recent: _Link | None = None
        self._count = 0  # chains made

    def _new_chain(self) -> int:
        self._count += 1
        return self._count - 1

    def add(self, grey: np.ndarray | None) -> str:
        """Chain the next frame (its small grey frame, None without a tracker) and say what it
        is now: ``linked`` (to the main chain), ``start`` (a new main chain begins), ``takeover``
        (a new chain becomes the main one) or ``loose`` (linked to no main chain yet)."""
        t = len(self._rotations)
        if self.tracker is None or grey is None:
            self._append(np.eye(3), self._new_chain())
            return "loose"
        padded = self.tracker.padded(grey)
        anchor = self._anchor
        if anchor is None:
            points = self.tracker.features(padded)
            if len(points) < self.tracker.settings.min_inliers:
                self._append(np.eye(3), self._new_chain())
                return "loose"
            return self._start(t, padded, points)
        found = self.tracker.link(anchor.padded, anchor.points, padded)
        if found is not None:
            self._join_anchor(t, padded, found)
            return "linked"
        status = self._join_recent(t, padded)
        if status != "takeover" and t - anchor.frame > self.max_gap:
            self._anchor = None  # lost: the frames after it link to nothing it knows
        return status

    def _append(self, rotation: np.ndarray, chain: int) -> None:
        self._rotations.append(rotation)
        self._chains.append(chain)
        self._skipped.append(False)
        self._lengths[chain] = self._lengths.get(chain, 0) + 1

    def _start(self, t: int, padded: np.ndarray, points: np.ndarray) -> str:
        chain = self._new_chain()
        self._main.add(chain)
        self._append(np.eye(3), chain)
        self._anchor = _Link(t, padded, points, chain)
        self._recent = None
        return "start"

    def _join_anchor(self, t: int, padded: np.ndarray, found: FrameLink) -> None:
        anchor = self._anchor
        assert anchor is not None
        start = self._rotations[anchor.frame]
        rotation = found.rotation @ start
        self._bridge(anchor, rotation, t)
        self._append(rotation, anchor.chain)
        self._anchor = _Link(t, padded, self.tracker.features(padded), anchor.chain)
        self._recent = None

    def _bridge(self, anchor: _Link, rotation: np.ndarray, t: int) -> None:
        """The frames between the ``anchor`` and frame ``t`` (of chained ``rotation``),
        skipped: their rotations on the quadratic through the frame before the anchor, the
        anchor and frame t (in rotation vectors about the anchor's), or on the geodesic
        where the anchor has no frame before it."""
        start, steps = self._rotations[anchor.frame], t - anchor.frame
        ahead = motion.rotation_log(rotation @ start.T)
        before = anchor.frame - 1
        back = None
        if before >= 0 and self._chains[before] == anchor.chain:
            back = motion.rotation_log(self._rotations[before] @ start.T)
        for frame in range(anchor.frame + 1, t):
            s = frame - anchor.frame
            if back is None:
                vector = ahead * s / steps
            else:  # r(s) = a s + b s^2 with r(-1) = back, r(steps) = ahead
                b = (ahead + back * steps) / (steps * (steps + 1))
                vector = (b - back) * s + b * s * s
            self._rotations[frame] = motion.rotation_exp(vector) @ start
            self._lengths[self._chains[frame]] -= 1
            self._chains[frame] = anchor.chain
            self._skipped[frame] = True

    def _join_recent(self, t: int, padded: np.ndarray) -> str:
        recent = self._recent
        points = self.tracker.features(padded)
        found = None
        if recent is not None and recent.frame == t - 1:
            found = self.tracker.link(recent.padded, recent.points, padded)
        if found is None:
            self._append(np.eye(3), self._new_chain())
            self._recent = _Link(t, padded, points, self._chains[-1])
            return "loose"
        self._append(found.rotation @ self._rotations[recent.frame], recent.chain)
        self._recent = _Link(t, padded, points, recent.chain)
        if self._lengths[recent.chain] > self.max_gap:  # a cut: the new chain holds
            self._main.add(recent.chain)
            self._anchor, self._recent = self._recent, None
            return "takeover"
        return "loose"

    def turned_deg(self, since: int) -> float | None:
        """The angle the camera turned from frame ``since`` to the last one, or None where
        they are not on one main chain."""
        last = len(self._rotations) - 1
        if since > last or self._chains[since] != self._chains[last]:
            return None
        if self._chains[last] not in self._main:
            return None
        return motion.rotation_angle_deg(self._rotations[last] @ self._rotations[since].T)

    def finish(self) -> Motion:
        """The segments: each main chain's run of frames, and each run of frames on no main
        chain (untracked, rotations the identity)."""
        count = len(self._rotations)
        rotations = np.array(self._rotations).reshape(count, 3, 3)
        tracked = np.array([c in self._main for c in self._chains], bool)
        rotations[~tracked] = np.eye(3)
        segments = np.zeros(count, int)
        for t in range(1, count):
            same = tracked[t] == tracked[t - 1] and (
                not tracked[t] or self._chains[t] == self._chains[t - 1]
            )
            segments[t] = segments[t - 1] + (0 if same else 1)
        skipped = np.array(self._skipped, bool) & tracked
        return Motion(rotations, segments, tracked, skipped)


@dataclass
class KeySchedule:
    """Which frames get an upright estimate (module docstring, 2)."""

    settings: TrackSettings
    last: int | None = None

    def wanted(self, frame: int, status: str, chain: MotionChain, previous: str | None) -> bool:
        """Whether ``frame``, whose ``status`` ``MotionChain.add`` gave (``previous``: the
        frame before's), is a key frame; remembers it."""
        s = self.settings
        if self.last is None:
            return self._take(frame)
        since = frame - self.last
        if since >= s.key_interval:
            return self._take(frame)
        if since < s.min_key_spacing:
            return False
        turned = chain.turned_deg(self.last)
        forced = status in ("start", "takeover") or (status == "loose" and previous == "linked")
        if forced or (turned is not None and turned >= s.key_motion_deg):
            return self._take(frame)
        return False

    def _take(self, frame: int) -> bool:
        self.last = frame
        return True


@dataclass
class UpTrack:
    """Each frame's up vector (``vectors`` (N, 3), NaN where it is left as it is), its time
    (``times`` (N,) seconds from the first frame), segment and motion (``Motion``), the key
    frames' ``answers``, and ``source``: ``image`` (estimated) or ``request`` (a known
    track)."""

    times: np.ndarray
    vectors: np.ndarray
    motion: Motion
    answers: list[Answer] = field(default_factory=list)
    source: str = "image"

    @property
    def levelled(self) -> np.ndarray:
        """(N,) whether each frame is rotated (its up vector known)."""
        return np.isfinite(self.vectors[:, 0])

    def rotation(self, frame: int) -> np.ndarray | None:
        """Q(v) of a frame, or None where it is left as it is."""
        v = self.vectors[frame]
        return sphere.align_rotation(v) if np.isfinite(v[0]) else None

    def summary(self) -> dict:
        """The job's figures (``docs/conventions.md`` angles, degrees)."""
        levelled = self.levelled
        tilts = np.degrees(np.arccos(np.clip(self.vectors[levelled, 2], -1.0, 1.0)))
        largest = None
        if levelled.any():
            frame = int(np.flatnonzero(levelled)[int(np.argmax(tilts))])
            largest = {
                "frame": frame,
                "time_s": float(self.times[frame]),
                "tilt_deg": float(tilts.max()),
            }
        answers = self.answers
        return {
            "frames": len(self.times),
            "levelled_frames": int(levelled.sum()),
            "key_frames": len(answers),
            "answers_used": sum(not a.rejected for a in answers),
            "abstained": sum(a.abstained for a in answers),
            "flipped_suspect": sum(a.flipped_suspect for a in answers),
            "rejected": sum(a.rejected and not a.abstained for a in answers),
            "segments": int(self.motion.segments.max() + 1) if len(self.times) else 0,
            "untracked_frames": int((~self.motion.tracked).sum()),
            "skipped_frames": int(self.motion.skipped.sum()),
            "median_tilt_deg": float(np.median(tilts)) if len(tilts) else None,
            "largest_correction": largest,
            "source": self.source,
        }


START_ANSWERS = 7  # the answers nearest in time whose medoid starts each robust mean


def _smoothed_at_keys(
    times: np.ndarray, w: np.ndarray, weights: np.ndarray, sigma_s: float, robust_deg: float
) -> np.ndarray:
    """The robust, time-weighted mean of the ``w`` (k, 3) around each of their ``times``,
    started from the medoid of the ``START_ANSWERS`` nearest (so that a window of a few
    answers, one of them flipped, still starts from the others)."""
    out = np.empty_like(w)
    for j, t in enumerate(times):
        nearest = np.argsort(np.abs(times - t), kind="stable")[:START_ANSWERS]
        start, _ = motion.robust_mean(w[nearest], weights[nearest], robust_deg, iterations=0)
        near = np.abs(times - t) <= 3.0 * sigma_s
        kernel = np.exp(-0.5 * ((times[near] - t) / sigma_s) ** 2)
        mean, _ = motion.robust_mean(w[near], weights[near] * kernel, robust_deg, start=start)
        out[j] = w[j] if mean is None else mean
    return out


def _interpolated(times: np.ndarray, key_times: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """Unit vectors at ``times``, along great circles between the ``keys`` at ``key_times``
    (increasing), held beyond the ends."""
    out = np.empty((len(times), 3))
    after = np.searchsorted(key_times, times, side="right")
    for i, t in enumerate(times):
        j = after[i]
        if j == 0:
            out[i] = keys[0]
        elif j == len(keys):
            out[i] = keys[-1]
        else:
            span = key_times[j] - key_times[j - 1]
            share = 0.0 if span <= 0 else (t - key_times[j - 1]) / span
            out[i] = motion.slerp(keys[j - 1], keys[j], share)
    return out


def fuse(
    times: np.ndarray, chained: Motion, answers: list[Answer], settings: TrackSettings
) -> UpTrack:
    """The track of a video's frames at ``times`` from their ``chained`` motion and the key
    frames' ``answers`` (module docstring, 3); fills each answer's residual and rejection."""
    count = len(times)
    vectors = np.full((count, 3), np.nan)
    by_frame = sorted(answers, key=lambda a: a.frame)
    for segment in range(int(chained.segments.max()) + 1 if count else 0):
        frames = np.flatnonzero(chained.segments == segment)
        inside = [
            a
            for a in by_frame
            if chained.segments[a.frame] == segment and not chained.skipped[a.frame]
        ]
        usable = [a for a in inside if a.weight > 0]
        if not usable:
            continue
        g = chained.rotations
        w = np.array([g[a.frame].T @ a.vector for a in usable])
        weights = np.array([a.weight for a in usable])
        key_times = times[[a.frame for a in usable]]
        tracked = bool(chained.tracked[frames[0]])
        sigma = settings.smoothing_s if tracked else settings.untracked_smoothing_s
        smooth = _smoothed_at_keys(key_times, w, weights, sigma, settings.robust_deg)
        base = _interpolated(times[frames], key_times, smooth)
        vectors[frames] = np.einsum("nij,nj->ni", g[frames], base)
    for a in by_frame:
        v = vectors[a.frame]
        a.residual_deg = (
            None if not np.isfinite(v[0]) else float(sphere.angular_error_deg(a.vector, v))
        )
        a.rejected = (
            a.weight <= 0
            or bool(chained.skipped[a.frame])
            or a.residual_deg is None
            or a.residual_deg > settings.outlier_deg
        )
    return UpTrack(np.asarray(times, float), vectors, chained, by_frame)


TRACK_COLUMNS = (
    "frame",
    "time_s",
    "x",
    "y",
    "z",
    "pitch_deg",
    "roll_deg",
    "tilt_deg",
    "segment",
    "motion",
    "key",
    "answer_x",
    "answer_y",
    "answer_z",
    "confidence",
    "abstained",
    "rejected",
)


def _motion_name(track: UpTrack, frame: int) -> str:
    if track.motion.skipped[frame]:
        return "skipped"
    return "tracked" if track.motion.tracked[frame] else "untracked"


def track_csv(track: UpTrack) -> str:
    """The track as CSV, one row per frame (``TRACK_COLUMNS``; x, y, z empty where the frame
    is left as it is; the answer's columns on key frames only); readable as a known track."""
    answers = {a.frame: a for a in track.answers}
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(TRACK_COLUMNS)
    for frame, (t, v) in enumerate(zip(track.times, track.vectors, strict=True)):
        row: list[object] = [frame, f"{t:.6f}"]
        if np.isfinite(v[0]):
            pitch, roll = sphere.vector_to_pitch_roll(v)
            row += [f"{c:.7f}" for c in v] + [f"{pitch:.4f}", f"{roll:.4f}"]
            row.append(f"{sphere.tilt_deg(v):.4f}")
        else:
            row += [""] * 6
        row += [int(track.motion.segments[frame]), _motion_name(track, frame)]
        a = answers.get(frame)
        if a is None:
            row += [0, "", "", "", "", "", ""]
        else:
            confidence = "" if a.confidence is None else f"{a.confidence:.4f}"
            row += [1, *(f"{c:.7f}" for c in a.vector), confidence]
            row += [int(a.abstained), int(a.rejected)]
        writer.writerow(row)
    return out.getvalue()


def _vector_or_none(v: np.ndarray) -> list[float] | None:
    return [float(c) for c in v] if np.isfinite(v[0]) else None


def track_json(track: UpTrack) -> dict:
    """The track as JSON: each frame's up vector (null where left as it is), segment and
    motion; each key frame's answer; and the ``summary``."""
    frames = [
        {
            "frame": frame,
            "time_s": float(t),
            "upright": _vector_or_none(v),
            "segment": int(track.motion.segments[frame]),
            "motion": _motion_name(track, frame),
        }
        for frame, (t, v) in enumerate(zip(track.times, track.vectors, strict=True))
    ]
    keys = [
        {
            "frame": a.frame,
            "time_s": float(track.times[a.frame]),
            "answer": [float(c) for c in a.vector],
            "confidence": a.confidence,
            "weight": a.weight,
            "abstained": a.abstained,
            "flipped_suspect": a.flipped_suspect,
            "residual_deg": a.residual_deg,
            "rejected": a.rejected,
        }
        for a in track.answers
    ]
    return {
        "conventions": "docs/conventions.md: upright is the world's up in the frame; each "
        "frame is levelled by Q(upright), the smallest rotation taking it to +z",
        "frames": frames,
        "key_frames": keys,
        "summary": track.summary(),
    }


MAX_TRACK_ROWS = 1_000_000


@dataclass(frozen=True)
class KnownTrack:
    """A caller's up track: unit ``vectors`` (n, 3) at ``times`` (seconds from the first
    frame) or at frame indices (``frames``), increasing."""

    vectors: np.ndarray
    times: np.ndarray | None = None
    frames: np.ndarray | None = None

    def at(self, times: np.ndarray) -> np.ndarray:
        """The track at each of a video's frame ``times`` (by index where it gives frames),
        along great circles between its rows, held beyond its ends."""
        where = np.arange(len(times), dtype=float) if self.frames is not None else times
        keys = self.frames if self.frames is not None else self.times
        return _interpolated(np.asarray(where, float), np.asarray(keys, float), self.vectors)

    def track(self, times: np.ndarray) -> UpTrack:
        """The ``UpTrack`` of a video's frames at ``times``: this track, every frame one
        untracked segment."""
        count = len(times)
        still = Motion(
            np.broadcast_to(np.eye(3), (count, 3, 3)).copy(),
            np.zeros(count, int),
            np.zeros(count, bool),
            np.zeros(count, bool),
        )
        return UpTrack(np.asarray(times, float), self.at(times), still, source="request")


def _invalid(message: str) -> InputError:
    return InputError("invalid_track", message)


def read_known_track(text: str) -> KnownTrack:
    """A known track from CSV ``text`` (module docstring); ``InputError("invalid_track")``
    saying what is wrong. Rows without a vector (empty x) are skipped."""
    rows = csv.DictReader(io.StringIO(text))
    names = {(n or "").strip().lower(): n for n in rows.fieldnames or []}
    by = "frame" if "frame" in names else "time_s" if "time_s" in names else None
    if by is None:
        raise _invalid("the track's header needs a 'frame' or a 'time_s' column")
    xyz = {"x", "y", "z"} <= names.keys()
    if not (xyz or {"pitch_deg", "roll_deg"} <= names.keys()):
        raise _invalid("the track's header needs x, y, z or pitch_deg, roll_deg columns")
    keys, vectors = [], []
    for number, row in enumerate(rows, start=2):
        if number > MAX_TRACK_ROWS + 1:
            raise _invalid(f"the track has more than {MAX_TRACK_ROWS} rows")

        def value(column: str, row: dict = row) -> str:
            return (row.get(names[column]) or "").strip()

        if not value("x" if xyz else "pitch_deg"):
            continue
        try:
            key = float(value(by))
            if xyz:
                v = sphere.as_unit_vector([float(value(c)) for c in ("x", "y", "z")])
            else:
                angles = (float(value("pitch_deg")), float(value("roll_deg")))
                v = sphere.as_unit_vector(sphere.pitch_roll_to_vector(*angles))
        except ValueError as exc:
            raise _invalid(f"line {number}: {exc}") from exc
        if not math.isfinite(key) or (keys and key <= keys[-1]):
            raise _invalid(f"line {number}: the {by} values must be finite and increase")
        keys.append(key)
        vectors.append(v)
    if not keys:
        raise _invalid("the track has no rows with an up vector")
    values = np.array(keys)
    if by == "frame":
        return KnownTrack(np.array(vectors), frames=values)
    return KnownTrack(np.array(vectors), times=values)
