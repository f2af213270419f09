"""Pydantic schemas of the HTTP API (vectors: unit, docs/conventions.md frame; angles: degrees)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field

from service.io.video import ENCODERS, PRESETS
from service.io.xmp import PhotoSphere

ModelChoice = Literal["vectorup", "anglesup"]
ImageFormat = Literal["jpeg", "png", "webp"]
Orientation = Literal["upright", "any"]
MetadataUse = Literal["prior", "use", "ignore"]
PointFrame = Literal["camera", "gravity"]


class ErrorDetail(BaseModel):
    code: str = Field(description="stable machine-readable code, e.g. 'not_equirectangular'")
    message: str = Field(description="what went wrong, for people")


class ErrorResponse(BaseModel):
    error: ErrorDetail


class InputInfo(BaseModel):
    """The upload as received, and anything the service changed about it."""

    width: int
    height: int
    format: str = Field(description="jpeg, png, webp or tiff")
    notes: list[str] = Field(description="changes made to the input, e.g. 'alpha channel dropped'")
    photo_sphere: PhotoSphere | None = Field(
        None, description="the file's Photo Sphere XMP; null where it has none"
    )
    partial: bool = Field(
        False,
        description="a partial photo sphere placed in its full canvas (its cropped area): "
        "the answer is in the full canvas, depth 0 outside the captured part",
    )


class MetadataPoseInfo(BaseModel):
    """A camera pose from the file (GPano, degrees: heading clockwise from north, pitch above
    the horizon, roll turning the horizon counterclockwise; docs/conventions.md)."""

    heading_deg: float | None
    pitch_deg: float
    roll_deg: float


class AxisOpinions(BaseModel):
    """The up vector that each opinion on the frame's axis chose alone."""

    axisup: list[float] = Field(
        description="AxisUp's choice among the frame's six signed axes, [x, y, z] in the "
        "input's frame (it sees the whole panorama at 320x160)"
    )
    views: list[float] | None = Field(
        description="the views' choice (the frame's cube faces at 224 px, where objects are "
        "recognisable); null without a views model"
    )
    agree: bool | None = Field(
        description="whether the two chose the same axis; false sets flipped_suspect, gives "
        "the disputed answers' confidence and, under orientation=upright, abstains from 5 "
        "degrees of tilt; null without a views model"
    )


class UprightResponse(BaseModel):
    """The estimated upright vector of a panorama."""

    upright: list[float] = Field(description="unit vector [x, y, z] pointing to the world's up")
    tilt_deg: float = Field(description="angle between upright and +z")
    pitch_deg: float = Field(
        description="pitch of upright (docs/conventions.md); a Photo "
        "Sphere's PosePitchDegrees is the same"
    )
    roll_deg: float = Field(
        description="roll of upright (docs/conventions.md); a Photo "
        "Sphere's PoseRollDegrees is its negative"
    )
    rotation: list[list[float]] = Field(description="Q(v), 3x3: aligned(d) = input(Q^T d)")
    confidence: float | None = Field(
        description="0..1: the augmented views' agreement; when refined, the line evidence's, "
        "raised by the views' as far as the CNN's vector agrees with the refined one; null "
        "when neither gives evidence or the caller gave the vector"
    )
    spread_deg: float | None = Field(
        description="median angle of the CNN's test-time views to their estimate, degrees "
        "(null where one view was used)"
    )
    flipped_suspect: bool = Field(
        description="the answer may be on its side or upside down: the axis's posterior is "
        "under 0.9, the CNN's views disagree about up and down, AxisUp and the views disagree "
        "(axis_opinions), or the answer abstained"
    )
    axis_opinions: AxisOpinions | None = Field(
        description="what AxisUp and the views each chose alone; null where no axis decision "
        "was made (refine=false, or the vector was given)"
    )
    refined: bool = Field(description="vanishing points of line segments refined the vector")
    inliers: int = Field(description="line segments supporting the refined vertical")
    refine_reason: str | None = Field(
        description="how the lines refined the vector, or why the model's vector was kept "
        "(e.g. too few line segments); null when refinement was off or the caller gave the vector"
    )
    model: str = Field(
        description="name of the model's manifest (e.g. vectorup-int8, anglesup), or caller "
        "(the vector was given)"
    )
    orientation: Literal["upright", "any", "metadata"] | None = Field(
        description="the orientation prior that weighed the axis decision: upright (captures "
        "close to level, the default), any (every orientation equally likely) or metadata "
        "(centred on the file's pose); null where no decision was made (refine=false, or the "
        "vector was given)"
    )
    source: Literal["request", "metadata", "image"] = Field(
        description="where upright came from: the caller's upright, the file's pose "
        "(metadata=use), or the image"
    )
    metadata_pose: MetadataPoseInfo | None = Field(
        description="the camera pose the file's Photo Sphere XMP gives; null without one"
    )
    metadata_upright: list[float] | None = Field(
        description="the up vector of metadata_pose, [x, y, z]; null without one"
    )
    metadata_angle_deg: float | None = Field(
        description="angle between an answer from the image and metadata_upright, degrees"
    )
    metadata_disagrees: bool = Field(
        description="the image's answer lies over 3 degrees from the file's pose"
    )
    abstained: bool = Field(
        description="the evidence did not clearly favour one answer under the prior: upright "
        "is the most likely vector, but /pipeline leaves the panorama as it is"
    )
    abstain_reason: str | None = Field(description="why it abstained; null when it did not")
    input: InputInfo
    timings_ms: dict[str, float]


class HealthResponse(BaseModel):
    status: str


class EncodedImage(BaseModel):
    """A binary result inside JSON."""

    media_type: str = Field(description="image/jpeg, image/png, image/webp or image/x-exr")
    width: int
    height: int
    data: str = Field(description="base64 of the encoded file")


class DepthAlignment(BaseModel):
    """How a perspective model's views, or an affine model's output, became one depth."""

    views: int = Field(description="views the model ran on (1: one panorama)")
    pairs: int = Field(description="pairs of views that overlap")
    scales: list[float] = Field(description="each view's output scale, relative")
    shifts: list[float] = Field(description="each view's output shift (0 unless affine)")
    shift_source: Literal["floor", "assumed_zero", "none"] = Field(
        description="where an affine output's shift came from: floor (the horizontal planes "
        "below the camera), assumed_zero (no floor found: the shift is taken as 0 and the depth "
        "may bend), none (no shift to solve)"
    )
    floor_views: int = Field(description="views whose floor gave their shift")
    overlap_residual: float | None = Field(
        description="median relative disagreement of two views where they overlap, after "
        "alignment (null for one view)"
    )


class PipelineResponse(UprightResponse):
    """The rotation-aware depth pipeline's answer (paper Eq. 2)."""

    applied: bool = Field(
        description="whether the image was rotated (tilt >= threshold_deg and not abstained)"
    )
    applied_reason: str = Field(
        description="why it was or was not rotated: the tilt against threshold_deg, or the "
        "abstention"
    )
    derotated: bool = Field(description="whether the depth was rotated back onto the input")
    threshold_deg: float
    aligned_image: EncodedImage
    depth: EncodedImage = Field(
        description="float32 EXR, channel Y, distance along the ray (metres when depth_metric), "
        "0 = invalid, input size; aligned with the input when derotated, with aligned_image "
        "otherwise"
    )
    depth_metric: bool = Field(
        description="whether depth values are metres (scaled from the floor, or a metric depth "
        "model); when false they are relative: right up to one unknown scale per image"
    )
    scale_source: Literal["floor", "model", "none"] = Field(
        description="where the metres came from: floor (the floor found below the camera, "
        "camera_height_m above it), model (a metric depth model), none (relative depth)"
    )
    camera_height_m: float | None = Field(
        description="the camera height the floor scale assumed, metres (null unless floor)"
    )
    floor_inlier_share: float = Field(
        description="share of the view below the horizon on the floor plane found (0..1)"
    )
    room_height_m: float | None = Field(
        description="floor to ceiling, metres, where a ceiling was found too (a sanity check)"
    )
    room_height_plausible: bool | None = Field(
        description="whether room_height_m lies within 2-5 m (null without a ceiling)"
    )
    scale_reason: str | None = Field(
        description="why the depth stayed relative, or why the room height is implausible"
    )
    depth_model: str = Field(description="the depth model that answered (GET /models)")
    depth_alignment: DepthAlignment | None = Field(
        description="how a perspective model's views or an affine model's shift were solved; "
        "null for a panorama model known up to a scale (the bundled one)"
    )


JobState = Literal["queued", "running", "done", "failed", "cancelled"]
VideoCodec = Literal[tuple(ENCODERS)]  # h264, h265
VideoPreset = Literal[PRESETS]  # the encoders' presets, fastest first


class JobError(BaseModel):
    """Why a job failed: the code and message an HTTP error would carry, and its status."""

    code: str = Field(description="stable machine-readable code, e.g. 'corrupt_video'")
    message: str
    status: int = Field(description="the HTTP status this error has elsewhere: 4xx for inputs")


class AudioStreamInfo(BaseModel):
    index: int
    codec: str
    sample_rate: int
    channels: int


class SphericalInfo(BaseModel):
    """The input's spherical video metadata (Spherical Video V2, or V1's XMP)."""

    version: Literal["v1", "v2"]
    projection: str
    stereo: str
    yaw_deg: float = Field(description="the projection's pose (V2 prhd), degrees")
    pitch_deg: float
    roll_deg: float
    software: str | None


class VideoInputInfo(BaseModel):
    """The uploaded video as its header describes it, and what the service changed."""

    container: str = Field(description="mp4, matroska, mpegts or avi")
    codec: str
    width: int
    height: int
    pixel_format: str
    frame_rate: float = Field(description="frames per second (the stream's average)")
    frames: int = Field(description="declared by the header (or estimated from its duration)")
    duration_s: float
    audio: list[AudioStreamInfo] = Field(description="copied packet for packet into the output")
    spherical: SphericalInfo | None = Field(
        description="null where the file has none (2:1 frames are then taken as equirectangular)"
    )
    notes: list[str] = Field(description="what the output does not carry over, or assumes")


class LargestCorrection(BaseModel):
    frame: int
    time_s: float
    tilt_deg: float = Field(description="the largest tilt levelled, degrees")


class VideoSummary(BaseModel):
    """The job's figures: the frames, key frames and their answers, the motion."""

    frames: int
    levelled_frames: int = Field(description="frames rotated (the others left as they are)")
    key_frames: int = Field(description="frames the upright estimate ran on")
    answers_used: int = Field(description="key-frame answers that weigh in the track")
    abstained: int = Field(description="answers that abstained (weight 0)")
    flipped_suspect: int
    rejected: int = Field(
        description="answers not abstaining but left out: over 10 degrees from the track, or "
        "on a frame bridged over"
    )
    segments: int = Field(description="runs of frames chained by the motion, and cuts between")
    untracked_frames: int = Field(description="frames the motion could not chain")
    skipped_frames: int = Field(description="frames bridged over (replaced, blank, glitched)")
    median_tilt_deg: float | None
    largest_correction: LargestCorrection | None
    source: Literal["image", "request"] = Field(
        description="image: estimated; request: the caller's track"
    )


class VideoOutputInfo(BaseModel):
    codec: VideoCodec
    crf: int = Field(description="the constant rate factor (lower is better; 0 lossless)")
    preset: str
    pixel_format: str
    bytes: int


class JobResponse(BaseModel):
    """A video job: where it stands, and once done its figures and downloads."""

    id: str
    state: JobState
    phase: Literal["queued", "analysing", "levelling", "finished"]
    progress: float = Field(description="0..1 of the whole job")
    frames_done: int = Field(description="frames of the phase done")
    frames_total: int
    created_at: str = Field(description="ISO 8601, UTC")
    started_at: str | None
    finished_at: str | None
    expires_at: str | None = Field(description="when a finished job's files are deleted")
    options: dict[str, str | int | None]
    input: VideoInputInfo | None
    summary: VideoSummary | None
    output: VideoOutputInfo | None
    timings_s: dict[str, float] = Field(
        description="analyse (with estimate, the estimates' own share), level, total"
    )
    eta_s: float | None = Field(description="seconds left, from the progress so far")
    error: JobError | None
    links: dict[str, str] = Field(
        description="self; once done: video (the levelled MP4), track_csv, track_json"
    )
