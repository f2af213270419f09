"""The orientation prior: how likely each pose of the camera is before the image is seen, and
the posterior it gives over the candidate up vectors that the evidence offers.

``upright`` (the service's default): real captures are close to level, since most 360
cameras level themselves or stand on a tripod, and a handheld one is tilted by tens of
degrees at most. Its density over up vectors u is a Gaussian in the tilt (the angle of u from
the input's +z) of spread ``sigma_deg``, mixed with the uniform sphere at weight ``floor`` so
that strong evidence still wins: p(u) = (1 - floor) g(tilt) / Z + floor / 4 pi, per
steradian. AxisUp's probabilities are the evidence, tempered by the power ``evidence_power``:
a classifier trained on the six axes equally often is overconfident on photos unlike its
training data, and tempering lets the prior outweigh a confident but unsupported answer.
``any``: every orientation equally likely and the evidence as it is (ceiling mounts, drones,
tumbling cameras, the paper's protocol), today's decision exactly.

Where no lines exist, the evidence is the CNN's vector alone, whose errors on a scene are
mostly a bias of that scene: a mixture of a small core and a wide tail (``ErrorModel``). Its
posterior is that of the core (``OrientationPrior.core_posterior``): whether the camera is
tilted as the CNN says, or level with the CNN off, is then seldom clear.

A second opinion on a frame's axes, the views' (``service.inference.views``), enters as a
factor of its own: exp(b E) with E the views' summed log probabilities and b the power fitted
for it (its manifest's ``evidence_power``), so that the posterior is P^power exp(b E) p(u).

Under ``upright`` the answer *abstains* when the posterior of the chosen candidate is below
``abstain_below``, or when the two opinions disagree on the axis (each one's own choice
differs), and it lies ``level_deg`` or more from the input's +z (nearer, acting on it and
leaving the panorama as it is differ by less than that): the panorama is then best left as it
is (``/pipeline`` does not rotate it).
The parameters were chosen on training-side data (``docs/results.md``, the orientation prior).

``metadata``: where the file gives the camera's pose (Photo Sphere XMP, an IMU's), the same
prior centred on the pose's up vector with a spread of ``METADATA_SIGMA_DEG`` (``centred_on``):
the image still decides, and strong evidence against a wrong or stale pose still wins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from service.geometry import sphere

ORIENTATIONS = ("upright", "any")
DEFAULT_ORIENTATION = "upright"
METADATA_SIGMA_DEG = 5.0  # a camera IMU's pose error is a degree or two; stitching adds some


@dataclass(frozen=True)
class ErrorModel:
    """An estimate's angular errors as two isotropic Gaussians on the tangent plane: a share
    ``core`` of spread ``core_deg``, the rest of spread ``tail_deg`` (degrees)."""

    core: float
    core_deg: float
    tail_deg: float


# the CNN's line-free answers: an EM fit to 122 answers on level and handheld views of the
# selection fold (``docs/results.md``, the orientation prior)
LINE_FREE_ERRORS = ErrorModel(0.55, 2.0, 12.5)


def softmax(log_weights: np.ndarray) -> np.ndarray:
    """exp(w) normalised over the last axis, computed stably."""
    weights = np.exp(log_weights - np.max(log_weights, axis=-1, keepdims=True))
    return weights / weights.sum(axis=-1, keepdims=True)


@dataclass(frozen=True)
class OrientationPrior:
    """A prior over the camera's up vector and the evidence's tempering (module docstring).

    ``sigma_deg``: the Gaussian's spread in tilt, degrees (inf: uniform); ``floor``: the
    uniform sphere's weight in [0, 1]; ``evidence_power``: the power on AxisUp's
    probabilities; ``abstain_below``: the posterior under which an answer ``level_deg`` or
    more from +z abstains (0: never); ``centre``: the unit vector the Gaussian is centred on
    (the input's +z, or a pose from the file's metadata).
    """

    name: str
    sigma_deg: float = math.inf
    floor: float = 1.0
    evidence_power: float = 1.0
    abstain_below: float = 0.0
    level_deg: float = 5.0
    centre: tuple[float, float, float] = tuple(sphere.UP)
    _norm: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not 0.0 <= self.floor <= 1.0 or self.evidence_power <= 0 or self.sigma_deg <= 0:
            raise ValueError(f"invalid orientation prior {self}")
        norm = 1.0
        if math.isfinite(self.sigma_deg):  # Z = 2 pi int_0^pi g(t) sin t dt, numerically
            t = np.linspace(0.0, math.pi, 4001)
            g = np.exp(-0.5 * (t / math.radians(self.sigma_deg)) ** 2) * np.sin(t)
            norm = float(2.0 * math.pi * np.sum((g[1:] + g[:-1]) * 0.5 * np.diff(t)))
        object.__setattr__(self, "_norm", norm)

    @property
    def uniform(self) -> bool:
        """Whether every orientation is equally likely (the ``any`` prior)."""
        return self.floor >= 1.0 or not math.isfinite(self.sigma_deg)

    def density(self, up: np.ndarray) -> np.ndarray:
        """p(u) per steradian of unit vectors ``up`` (..., 3) in the input's frame."""
        up = np.asarray(up, float)
        if self.uniform:
            return np.full(up.shape[:-1], 1.0 / (4.0 * math.pi))
        tilt = np.arccos(np.clip(up @ np.asarray(self.centre), -1.0, 1.0))
        gauss = np.exp(-0.5 * (tilt / math.radians(self.sigma_deg)) ** 2) / self._norm
        return (1.0 - self.floor) * gauss + self.floor / (4.0 * math.pi)

    def posterior(
        self,
        candidates: np.ndarray,
        probabilities: np.ndarray,
        views: np.ndarray | None = None,
    ) -> np.ndarray:
        """The posterior over ``candidates`` (k, 3), unit up vectors in the input's frame,
        given the evidence's ``probabilities`` (k,) for them and, when given, the views'
        weighed log evidence ``views`` (k,; b E): P^power exp(b E) p(u), normalised. The
        ``any`` prior without views gives back the probabilities as they are."""
        probabilities = np.asarray(probabilities, float)
        if views is None and self.uniform and self.evidence_power == 1.0:
            return probabilities / probabilities.sum()
        log_weights = self.evidence_power * np.log(np.clip(probabilities, 1e-12, 1.0))
        if views is not None:
            log_weights = log_weights + np.asarray(views, float)
        if not self.uniform:
            log_weights = log_weights + np.log(self.density(candidates))
        return softmax(log_weights)

    def core_posterior(self, up: np.ndarray, errors: ErrorModel = LINE_FREE_ERRORS) -> float:
        """The posterior that an estimate ``up`` lies in the core of its ``errors`` (the truth
        close to it), not in their tail, under this prior: each component's marginal density
        at ``up``, the prior's Gaussian widened by the component's spread (small angles),
        plus the uniform floor. The uniform prior gives the core's share."""
        if self.uniform:
            return errors.core
        tilt = math.acos(float(np.clip(np.asarray(up, float) @ self.centre, -1.0, 1.0)))
        marginals = []
        for share, spread_deg in (
            (errors.core, errors.core_deg),
            (1 - errors.core, errors.tail_deg),
        ):
            width = math.radians(self.sigma_deg) ** 2 + math.radians(spread_deg) ** 2
            gauss = math.exp(-0.5 * tilt**2 / width) / (2.0 * math.pi * width)
            marginals.append(share * ((1.0 - self.floor) * gauss + self.floor / (4.0 * math.pi)))
        return marginals[0] / sum(marginals)

    def line_free_posterior(self, axis_probability: float, up: np.ndarray) -> float:
        """The posterior of a line-free answer ``up`` whose axis AxisUp chose with posterior
        ``axis_probability``: times its ``core_posterior`` (under the uniform prior that is
        the same for every answer, and left out)."""
        return axis_probability if self.uniform else axis_probability * self.core_posterior(up)

    def abstains(self, posterior: float, up: np.ndarray, disputed: bool = False) -> bool:
        """Whether an answer ``up`` of this posterior, its opinions ``disputed`` or not, is
        too unsure to act on (a prior that never abstains ignores the dispute too)."""
        tilt = math.degrees(math.acos(float(np.clip(np.asarray(up, float)[2], -1.0, 1.0))))
        unsure = posterior < self.abstain_below or (disputed and self.abstain_below > 0)
        return unsure and tilt >= self.level_deg


PRIORS = {
    "upright": OrientationPrior(
        "upright", sigma_deg=20.0, floor=0.05, evidence_power=0.5, abstain_below=0.9
    ),
    "any": OrientationPrior("any"),
}


def centred_on(prior: OrientationPrior, up: np.ndarray) -> OrientationPrior:
    """``prior`` (the default's when uniform) centred on a pose's unit up vector ``up``,
    with the spread ``METADATA_SIGMA_DEG``: the ``metadata`` prior."""
    base = PRIORS[DEFAULT_ORIENTATION] if prior.uniform else prior
    centre = tuple(float(x) for x in np.asarray(up, float) / np.linalg.norm(up))
    return replace(base, name="metadata", sigma_deg=METADATA_SIGMA_DEG, centre=centre)


def orientation_prior(name: str) -> OrientationPrior:
    """The prior of a request's ``orientation``; ``ValueError`` for an unknown name."""
    if name not in PRIORS:
        raise ValueError(f"orientation must be one of {ORIENTATIONS}. Got {name!r}.")
    return PRIORS[name]
