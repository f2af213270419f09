"""A file's Photo Sphere metadata in the pipeline: the pose it gives, how a request uses it, and
the GPano properties written on the aligned image.

``metadata`` request option: ``prior`` (the default) weighs the image's evidence with a prior
centred on the file's pose (``orientation.centred_on``); ``use`` takes the pose's vector as it
is and runs no upright model; ``ignore`` estimates from the image alone. The answer's
``source`` says where its vector came from: ``request`` (the caller's ``upright``),
``metadata`` or ``image``. An image-based answer more than ``AGREE_DEG`` from the file's pose
is flagged ``metadata_disagrees``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from service.geometry import sphere
from service.io.xmp import PhotoSphere

METADATA_USES = ("prior", "use", "ignore")
DEFAULT_METADATA_USE = "prior"
AGREE_DEG = 3.0


@dataclass(frozen=True)
class MetadataPose:
    """The camera pose a file declares (degrees, the specification's conventions; heading
    None when absent) and its up vector in the image's frame."""

    heading_deg: float | None
    pitch_deg: float
    roll_deg: float
    vector: np.ndarray


def metadata_pose(photo_sphere: PhotoSphere | None) -> MetadataPose | None:
    """The pose of a file's Photo Sphere properties, None where they give no pitch and roll."""
    if photo_sphere is None or not photo_sphere.has_pose:
        return None
    pitch, roll = float(photo_sphere.pitch_deg), float(photo_sphere.roll_deg)
    if not -90.0 <= pitch <= 90.0:
        return None
    vector = sphere.photo_sphere_pose_to_vector(pitch, roll)
    return MetadataPose(photo_sphere.heading_deg, pitch, roll, vector)


def pose_fields(pose: MetadataPose | None, v: np.ndarray, source: str) -> dict:
    """The answer's ``source``, ``metadata_pose``, ``metadata_upright`` and, for an answer
    from the image, its angle to the file's pose and whether they disagree."""
    angle, given = None, None
    if pose is not None:
        given = {"heading_deg": pose.heading_deg, "pitch_deg": pose.pitch_deg}
        given["roll_deg"] = pose.roll_deg
    if pose is not None and source == "image":
        angle = float(sphere.angular_error_deg(pose.vector, sphere.as_unit_vector(v)))
    return {
        "source": source,
        "metadata_pose": given,
        "metadata_upright": None if pose is None else [float(x) for x in pose.vector],
        "metadata_angle_deg": angle,
        "metadata_disagrees": angle is not None and angle > AGREE_DEG,
    }


def output_photo_sphere(
    photo_sphere: PhotoSphere | None,
    shape: tuple[int, ...],
    output_vector: np.ndarray | None,
) -> PhotoSphere:
    """The GPano properties of an aligned output of ``shape`` (a full canvas): equirectangular,
    shown in a panorama viewer, full and cropped sizes, the input's heading and initial view,
    and the output's pitch and roll: those of ``output_vector``, its up vector (0 and 0 when
    it was rotated upright; None: the input's own pose, if it gave one)."""
    height, width = shape[:2]
    source = photo_sphere or PhotoSphere()
    pitch, roll = source.pitch_deg, source.roll_deg
    if output_vector is not None:
        pitch, roll = sphere.vector_to_photo_sphere_pose(output_vector)
    return replace(
        source,
        projection="equirectangular",
        use_panorama_viewer=True,
        full_width=width,
        full_height=height,
        cropped_width=width,
        cropped_height=height,
        cropped_left=0,
        cropped_top=0,
        pitch_deg=None if pitch is None else round(pitch, 4) + 0.0,
        roll_deg=None if roll is None else round(roll, 4) + 0.0,
    )
