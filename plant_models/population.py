"""A seeded population of synthetic walkers: body size and individual gait signatures.

A gait signature is a handful of shared latent factors, each a standard-normal number per person,
that shape several channels at once (see :mod:`plant_models.gait` for the loadings), plus a
per-person seed for the independent residual of each channel. Factor values are continuous draws,
so subjects from other seeds have factor values the training subjects did not.

Anthropometry (adults): leg length ~ N(0.90, 0.05) m clipped to [0.75, 1.05]; body mass
correlated with leg length (r = 0.5), mean 72 kg, SD 12 kg, clipped to [45, 120] kg.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from plant_models.errors import PlantValueError

FACTOR_NAMES: tuple[str, ...] = (
    "stride_length",
    "pelvic_tilt",
    "knee_swing_flexion",
    "stance_crouch",
    "push_off_strength",
    "ankle_offset",
    "toe_off_timing",
    "loading_response",
    "cadence",
)
"""Shared latent factors (standard normal). What each one shapes:

- ``stride_length``: hip flexion/extension range, knee swing flexion, lower cadence.
- ``pelvic_tilt``: anterior pelvic tilt with compensating hip flexion (thigh changes less).
- ``knee_swing_flexion``: peak knee flexion in swing, with thigh flexion in late swing.
- ``stance_crouch``: knee and hip flexion in stance, knee extensor moment and knee force.
- ``push_off_strength``: ankle plantarflexor moment peak, plantarflexion at toe off, second
  vertical-GRF hump, forefoot and toe pressures.
- ``ankle_offset``: foot/shoe geometry: ankle angle relative to shank during foot flat, and
  ankle angle in swing.
- ``toe_off_timing``: time warp of the cycle (stance share), moving every event and channel.
- ``loading_response``: first vertical-GRF hump, heel pressure, knee flexion and knee moment in
  loading response.
- ``cadence``: individual cadence beyond what stride length implies.
"""

LEG_LENGTH_MEAN_M = 0.90
LEG_LENGTH_SD_M = 0.05
MASS_MEAN_KG = 72.0
MASS_SD_KG = 12.0


@dataclass(frozen=True)
class Subject:
    """One synthetic walker.

    Parameters
    ----------
    subject_id : int
        Identifier (>= 0), used in file names and in per-stride random streams.
    body_mass_kg : float
        Body mass, 30..200 kg.
    leg_length_m : float
        Leg length (greater trochanter to floor), 0.5..1.3 m.
    factors : tuple of float, length len(FACTOR_NAMES)
        Gait-signature factor values (standard-normal units), in :data:`FACTOR_NAMES` order.
    signature_seed : int
        Seed of the person's independent per-channel residual shapes.
    residual_scale : float
        Scale of those residual shapes (and of the insole gain deviations): 1 for a person of
        the population, 0 for the population average, which has no individual signature.
    """

    subject_id: int
    body_mass_kg: float
    leg_length_m: float
    factors: tuple[float, ...]
    signature_seed: int
    residual_scale: float = 1.0

    def __post_init__(self) -> None:
        if int(self.subject_id) != self.subject_id or self.subject_id < 0:
            raise PlantValueError(f"subject_id: expected an integer >= 0, got {self.subject_id!r}")
        if not 30.0 <= float(self.body_mass_kg) <= 200.0:
            raise PlantValueError(
                f"body_mass_kg: expected 30..200 kg, got {self.body_mass_kg!r}"
            )
        if not 0.5 <= float(self.leg_length_m) <= 1.3:
            raise PlantValueError(f"leg_length_m: expected 0.5..1.3 m, got {self.leg_length_m!r}")
        f = tuple(float(x) for x in self.factors)
        if len(f) != len(FACTOR_NAMES) or not all(np.isfinite(f)):
            raise PlantValueError(
                f"factors: expected {len(FACTOR_NAMES)} finite values ({', '.join(FACTOR_NAMES)})"
                f", got {self.factors!r}"
            )
        if abs(max(f, key=abs, default=0.0)) > 6.0:
            raise PlantValueError(f"factors: values must lie within +-6 SD, got {f}")
        if int(self.signature_seed) < 0:
            raise PlantValueError(f"signature_seed: expected >= 0, got {self.signature_seed!r}")
        object.__setattr__(self, "subject_id", int(self.subject_id))
        object.__setattr__(self, "body_mass_kg", float(self.body_mass_kg))
        object.__setattr__(self, "leg_length_m", float(self.leg_length_m))
        object.__setattr__(self, "factors", f)
        if not (np.isfinite(self.residual_scale) and 0.0 <= float(self.residual_scale) <= 3.0):
            raise PlantValueError(
                f"residual_scale: expected 0..3, got {self.residual_scale!r}"
            )
        object.__setattr__(self, "signature_seed", int(self.signature_seed))
        object.__setattr__(self, "residual_scale", float(self.residual_scale))

    def factor(self, name: str) -> float:
        """Value of one named factor."""
        if name not in FACTOR_NAMES:
            raise PlantValueError(f"factor: expected one of {FACTOR_NAMES}, got {name!r}")
        return self.factors[FACTOR_NAMES.index(name)]

    def to_dict(self) -> dict:
        """JSON-friendly description (factors by name)."""
        d = asdict(self)
        d["factors"] = dict(zip(FACTOR_NAMES, self.factors, strict=True))
        return d

    @classmethod
    def mean_subject(cls, subject_id: int = 0) -> Subject:
        """The population-average person (all factors and residual shapes zero)."""
        return cls(
            subject_id, MASS_MEAN_KG, LEG_LENGTH_MEAN_M, (0.0,) * len(FACTOR_NAMES), 0, 0.0
        )


def _draw_one(rng: np.random.Generator, subject_id: int) -> Subject:
    z_leg, z_mass_indep = rng.standard_normal(2)
    leg = float(np.clip(LEG_LENGTH_MEAN_M + LEG_LENGTH_SD_M * z_leg, 0.75, 1.05))
    z_mass = 0.5 * z_leg + np.sqrt(0.75) * z_mass_indep
    mass = float(np.clip(MASS_MEAN_KG + MASS_SD_KG * z_mass, 45.0, 120.0))
    factors = tuple(float(x) for x in np.clip(rng.standard_normal(len(FACTOR_NAMES)), -3.5, 3.5))
    sig = int(rng.integers(0, 2**31 - 1))
    return Subject(subject_id, mass, leg, factors, sig)


def draw_subjects(n: int, seed: int, first_id: int = 0) -> list[Subject]:
    """Draw ``n`` subjects from the population with ``numpy.random.default_rng(seed)``.

    Subject ids are ``first_id, first_id + 1, ...``. The same ``(n, seed)`` always gives the
    same people; the first ``k`` subjects do not depend on ``n``.
    """
    if int(n) != n or n < 1:
        raise PlantValueError(f"n: expected an integer >= 1, got {n!r}")
    if int(seed) != seed or seed < 0:
        raise PlantValueError(f"seed: expected an integer >= 0, got {seed!r}")
    rng = np.random.default_rng(int(seed))
    return [_draw_one(rng, int(first_id) + i) for i in range(int(n))]


def draw_subject(seed: int, subject_id: int | None = None) -> Subject:
    """Draw one subject from ``default_rng(seed)``; its id defaults to ``seed``."""
    if int(seed) != seed or seed < 0:
        raise PlantValueError(f"seed: expected an integer >= 0, got {seed!r}")
    sid = int(seed) if subject_id is None else int(subject_id)
    return _draw_one(np.random.default_rng([int(seed), 1]), sid)
