"""The synthetic walking human: curves, events, loads and sensors over time.

Model summary (sagittal plane, one instrumented leg):

- Phase. The continuous stride count ``Phi(t)`` integrates the stride frequency
  ``cadence(v(t)) / 120`` (cadence ~ ``100 * v**0.58`` steps/min, scaled per person by the
  ``stride_length`` and ``cadence`` factors, and by a smooth random process in time for
  stride-to-stride duration variability, CV about 2 %). Gait phase is ``100 * frac(Phi)`` %,
  heel strike at each integer. A per-person (and per-stride) smooth time warp
  (``toe_off_timing``) moves every event and every channel together.
- Mean curves. Each normative mean and SD curve (pelvis, hip, knee, ankle angle; knee and ankle
  moment) is a truncated Fourier series in phase (:data:`N_HARMONICS` harmonics) per speed
  class, interpolated piecewise-linearly in dimensionless speed ``v* = v / sqrt(g L)``.
  Children's curves (Schwartz 2008) are the shape reference for adults at equal ``v*``
  (dynamic similarity): angles unchanged; moments per kg scaled by ``L / L_REF_M`` (moment per
  kg ~ g L at equal v*), which puts the adult ankle peak at about 1.25-1.45 N.m/kg.
- Individual differences. For each variable, ``value = mean + sd * z`` with
  ``z = sum_k L_k(phase) f_k + sqrt(1 - sum_k L_k**2) r(phase)``: shared factors ``f_k``
  (:data:`plant_models.population.FACTOR_NAMES`) with phase-dependent loadings, plus an
  independent smooth residual ``r`` (unit pointwise variance) per variable and person. Each
  stride perturbs factors and residuals slightly; knots are blended smoothly across the stride
  so no channel jumps at stride boundaries.
- Segment kinematics: thigh = hip flexion - pelvic anterior tilt (that is, pelvis tilt measured
  posterior-positive + hip flexion), shank = thigh - knee flexion; from vertical, positive =
  distal end forward. Planar covariation: the shank's deviation from its mean path is shrunk to
  the spread the normative ankle SD implies in foot flat (:func:`_shank_deviation`), and the knee
  is ``thigh - shank``, so thigh and knee deviations covary as in real walking. During foot
  flat the ankle deviation follows the shank's inclination (ankle dorsiflexion = -shank +
  per-person foot/shoe offset); elsewhere it follows its own factors (push-off, offset) and
  residual.
- Vertical GRF (body weights) over stance: cubic spline through a loading peak (``P1``), a
  midstance valley and a push-off peak (``P2``), ~1.1-1.4 BW rising with speed, shaped by the
  ``loading_response`` and ``push_off_strength`` factors; zero in swing.
- Insoles: the centre of pressure travels heel -> lateral midfoot -> medial forefoot -> toe;
  each bladder reads the vertical load times a Gaussian footprint kernel around its position,
  scaled by body mass / foot area.
- Joint reaction forces (compressive axial, N/kg, positive = compression):
  ``ankle_force = GRF + max(M_a, 0) / r_achilles + max(-M_a, 0) / r_tibialis`` and
  ``knee_force = GRF + max(M_k, 0) / r_patellar + max(-M_k, 0) / r_hamstring
  + 0.4 * max(M_a, 0) / r_achilles`` (gastrocnemius share); moment arms scale with leg length.
  Moments are converted to N.m/kg for this.

Sign convention (stated once): ankle moment positive = plantarflexor (N.mm/kg); knee moment
positive = extensor; the actuator's load torque is ``ankle_moment * body_mass / 1000`` N.m,
positive plantarflexor (:func:`load_torque_Nm`). Angles in deg: ankle positive = dorsiflexion,
knee positive = flexion.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy.interpolate import CubicSpline

from pip_model.io import Recording
from plant_models.channels import LATENT_CHANNELS, OBSERVED_CHANNELS
from plant_models.errors import PlantValueError
from plant_models.normative import G_MPS2, class_weights, load_normative
from plant_models.population import FACTOR_NAMES, Subject
from plant_models.sensors import SensorChain, SensorConfig

N_HARMONICS = 16
L_REF_M = 0.75
"""Assumed mean leg length of the Schwartz 2008 children (moment scaling reference)."""
LOAD_TORQUE_CHANNEL = "load_torque_Nm"
CHANNEL_NAMES: tuple[str, ...] = (*OBSERVED_CHANNELS, *LATENT_CHANNELS, LOAD_TORQUE_CHANNEL)
"""Columns of :func:`simulate_walk` recordings (observed, latent, load torque)."""
MIN_SPEED_MPS = 0.2
MAX_SPEED_MPS = 2.5
CHUNK_S = 1.0
_VARS = ("PelvisAngles", "HipAngles", "KneeAngles", "AnkleAngles", "KneeMoment", "AnkleMoment")
_F = {name: i for i, name in enumerate(FACTOR_NAMES)}
_N_RESID = 3  # harmonics of the per-person residual shapes
_STRIDE_FACTOR_SD = 0.2
_STRIDE_RESID_SD = 0.25
_STRIDE_TIME_CV = 0.02
FOOT_OFFSET_DEG_PER_SD = 2.0
"""Ankle angle during foot flat per SD of the ``ankle_offset`` factor (foot and shoe geometry)."""


def load_torque_Nm(ankle_moment_Nmm_per_kg, body_mass_kg):
    """Actuator load torque (N.m, positive plantarflexor) from the ankle moment (N.mm/kg)."""
    return np.asarray(ankle_moment_Nmm_per_kg, dtype=float) * float(body_mass_kg) / 1000.0


def cadence_steps_per_min(speed_mps):
    """Population-mean cadence ``100 * v**0.58`` steps/min (array-friendly)."""
    return 100.0 * np.power(np.asarray(speed_mps, dtype=float), 0.58)


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


# --------------------------------------------------------------------------------------------
# speed profiles


@dataclass(frozen=True)
class SpeedProfile:
    """Walking speed over time.

    Parameters
    ----------
    kind : {"constant", "ramp", "steps"}
        ``ramp``: piecewise linear through ``(times_s, speeds_mps)``, held outside.
        ``steps``: speed ``speeds_mps[i]`` from ``times_s[i]`` on, each change a smooth
        (smoothstep) transition of ``transition_s`` starting at ``times_s[i]``.
    speeds_mps : tuple of float, shape (k,)
        Speeds, each in [MIN_SPEED_MPS, MAX_SPEED_MPS].
    times_s : tuple of float, shape (k,)
        Breakpoints, strictly increasing, >= 0 (``constant``: ``(0.0,)``).
    transition_s : float
        Duration of each step transition (> 0).
    """

    kind: str
    speeds_mps: tuple[float, ...]
    times_s: tuple[float, ...] = (0.0,)
    transition_s: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in ("constant", "ramp", "steps"):
            raise PlantValueError(
                f"kind: expected 'constant', 'ramp' or 'steps', got {self.kind!r}"
            )
        v = tuple(float(x) for x in np.atleast_1d(self.speeds_mps))
        t = tuple(float(x) for x in np.atleast_1d(self.times_s))
        if len(v) == 0 or len(v) != len(t):
            raise PlantValueError(
                f"speeds_mps and times_s: expected equal non-zero lengths, got {len(v)} and "
                f"{len(t)}"
            )
        for x in v:
            if not (np.isfinite(x) and MIN_SPEED_MPS <= x <= MAX_SPEED_MPS):
                raise PlantValueError(
                    f"speed_mps: expected {MIN_SPEED_MPS}..{MAX_SPEED_MPS} m/s, got {x!r}"
                )
        if not all(np.isfinite(t)) or t[0] < 0 or np.any(np.diff(t) <= 0):
            raise PlantValueError(f"times_s: expected strictly increasing values >= 0, got {t}")
        if self.kind == "constant" and len(v) != 1:
            raise PlantValueError(f"constant profile: expected one speed, got {len(v)}")
        if not (np.isfinite(self.transition_s) and self.transition_s > 0):
            raise PlantValueError(f"transition_s: expected > 0 s, got {self.transition_s!r}")
        object.__setattr__(self, "speeds_mps", v)
        object.__setattr__(self, "times_s", t)
        object.__setattr__(self, "transition_s", float(self.transition_s))

    @classmethod
    def constant(cls, speed_mps: float) -> SpeedProfile:
        """Constant speed."""
        return cls("constant", (speed_mps,), (0.0,))

    @classmethod
    def ramp(cls, start_mps: float, end_mps: float, start_s: float, end_s: float) -> SpeedProfile:
        """Linear ramp from ``start_mps`` at ``start_s`` to ``end_mps`` at ``end_s``."""
        return cls("ramp", (start_mps, end_mps), (start_s, end_s))

    @classmethod
    def steps(cls, speeds_mps, times_s, transition_s: float = 1.0) -> SpeedProfile:
        """Speed steps (smoothed over ``transition_s``) at ``times_s``."""
        return cls("steps", tuple(speeds_mps), tuple(times_s), transition_s)

    @classmethod
    def parse(cls, spec: str, duration_s: float) -> SpeedProfile:
        """Parse ``"1.1"``, ``"ramp:0.6:1.3"`` (over the whole duration) or
        ``"steps:0.6,0.9,1.2"`` (equal segments)."""
        spec = str(spec).strip()
        try:
            if spec.startswith("ramp:"):
                _, a, b = spec.split(":")
                return cls.ramp(float(a), float(b), 0.0, float(duration_s))
            if spec.startswith("steps:"):
                vs = [float(x) for x in spec[6:].split(",") if x.strip()]
                ts = [i * float(duration_s) / len(vs) for i in range(len(vs))]
                return cls.steps(vs, ts, transition_s=min(1.0, float(duration_s) / len(vs) / 2))
            return cls.constant(float(spec))
        except ValueError as exc:
            if isinstance(exc, PlantValueError):
                raise
            raise PlantValueError(
                f"speed profile: expected 'V', 'ramp:V0:V1' or 'steps:V0,V1,...', got {spec!r}"
            ) from None

    def speed_mps(self, t_s):
        """Speed (m/s) at times ``t_s`` (array_like, any shape; same shape back)."""
        t = np.asarray(t_s, dtype=float)
        v = np.asarray(self.speeds_mps)
        if self.kind == "constant":
            return np.full(t.shape, v[0])
        ts = np.asarray(self.times_s)
        if self.kind == "ramp":
            return np.interp(t, ts, v)
        out = np.full(t.shape, v[0])
        for i in range(1, v.size):
            out = out + (v[i] - v[i - 1]) * _smoothstep((t - ts[i]) / self.transition_s)
        return out

    def describe(self) -> str:
        """Short text, e.g. ``constant 1.1 m/s``."""
        pairs = ", ".join(
            f"{v:g} m/s @ {t:g} s" for v, t in zip(self.speeds_mps, self.times_s, strict=True)
        )
        return f"{self.kind} ({pairs})"


# --------------------------------------------------------------------------------------------
# normative curves as Fourier series


@lru_cache(maxsize=1)
def _fourier_bank() -> tuple[np.ndarray, np.ndarray]:
    """Fourier coefficients of mean and SD curves.

    Returns
    -------
    mean_coef, sd_coef : ndarray, shape (2H+1, n_vars * 5)
        Columns variable-major, then speed class.
    """
    norm = load_normative()
    phase = norm.phase_pct[:-1]  # 0..98, periodic
    basis = _fourier_basis(phase)
    cols_m, cols_s = [], []
    for var in _VARS:
        for c in range(5):
            cols_m.append(norm.mean[var][c, :-1])
            cols_s.append(norm.sd[var][c, :-1])
    mean_coef = np.linalg.lstsq(basis, np.array(cols_m).T, rcond=None)[0]
    sd_coef = np.linalg.lstsq(basis, np.array(cols_s).T, rcond=None)[0]
    return mean_coef, sd_coef


def _fourier_basis(phase_pct, n_harmonics: int = N_HARMONICS) -> np.ndarray:
    """Real Fourier basis, shape (n, 2H+1): 1, cos(h th), sin(h th)."""
    th = 2.0 * np.pi * np.asarray(phase_pct, dtype=float)[:, None] / 100.0
    h = np.arange(1, n_harmonics + 1)[None, :]
    return np.hstack([np.ones((th.shape[0], 1)), np.cos(h * th), np.sin(h * th)])


def normative_curves(phase_pct, vstar_values) -> tuple[dict, dict]:
    """Model mean and SD curves at given phases and dimensionless speeds.

    Parameters
    ----------
    phase_pct : ndarray, shape (n,)
    vstar_values : ndarray, shape (n,) or scalar

    Returns
    -------
    mean, sd : dict[str, ndarray of shape (n,)]
        Keyed by normative variable name (angles deg, moments N.mm/kg, child scale).
    """
    phase = np.atleast_1d(np.asarray(phase_pct, float))
    w = class_weights(np.broadcast_to(vstar_values, phase.shape))
    basis = _fourier_basis(phase)
    mc, sc = _fourier_bank()
    m_all = (basis @ mc).reshape(phase.size, len(_VARS), 5)
    s_all = (basis @ sc).reshape(phase.size, len(_VARS), 5)
    mean = {v: np.einsum("nc,nc->n", m_all[:, i], w) for i, v in enumerate(_VARS)}
    sd = {v: np.maximum(np.einsum("nc,nc->n", s_all[:, i], w), 0.5) for i, v in enumerate(_VARS)}
    return mean, sd


# --------------------------------------------------------------------------------------------
# event timing and loadings


def toe_off_fraction(vstar_values):
    """Normative toe-off phase as a fraction of the cycle (about 0.66 slow .. 0.61 fast)."""
    return 0.635 - 0.1 * (np.asarray(vstar_values, float) - 0.43)


def heel_off_stance_fraction(vstar_values):
    """Heel off as a fraction of stance (earlier when faster)."""
    return np.clip(0.55 - 0.25 * (np.asarray(vstar_values, float) - 0.43), 0.40, 0.65)


def _bump(phase, centre, width):
    """Periodic bump, max 1 at ``centre`` (pct), Gaussian-like half-width ``width`` (pct)."""
    k = 1.0 / (2.0 * np.pi * width / 100.0) ** 2
    return np.exp(k * (np.cos(2.0 * np.pi * (phase - centre) / 100.0) - 1.0))


def _loadings(phase) -> np.ndarray:
    """Factor loadings, shape (n, n_vars, n_factors), pointwise sum of squares <= 0.9."""
    n = phase.size
    L = np.zeros((n, len(_VARS), len(FACTOR_NAMES)))
    one = np.ones(n)
    P, H, K, A, KM, AM = range(6)
    L[:, P, _F["pelvic_tilt"]] = 0.85 * one
    L[:, H, _F["pelvic_tilt"]] = 0.55 * one
    L[:, H, _F["stride_length"]] = 0.5 * np.cos(2.0 * np.pi * (phase - 92.0) / 100.0)
    L[:, H, _F["stance_crouch"]] = 0.35 * _bump(phase, 25.0, 12.0)
    L[:, H, _F["knee_swing_flexion"]] = 0.3 * _bump(phase, 85.0, 10.0)
    L[:, K, _F["stride_length"]] = 0.3 * _bump(phase, 72.0, 10.0)
    L[:, K, _F["knee_swing_flexion"]] = 0.6 * _bump(phase, 72.0, 12.0)
    L[:, K, _F["stance_crouch"]] = 0.65 * _bump(phase, 28.0, 14.0)
    L[:, K, _F["loading_response"]] = 0.45 * _bump(phase, 12.0, 6.0)
    L[:, A, _F["push_off_strength"]] = -0.6 * _bump(phase, 62.0, 7.0)
    L[:, A, _F["ankle_offset"]] = 0.5 * one
    L[:, KM, _F["stance_crouch"]] = 0.5 * _bump(phase, 28.0, 14.0)
    L[:, KM, _F["loading_response"]] = 0.5 * _bump(phase, 12.0, 6.0)
    L[:, KM, _F["stride_length"]] = 0.3 * _bump(phase, 95.0, 8.0)
    L[:, AM, _F["push_off_strength"]] = 0.65 * _bump(phase, 48.0, 9.0)
    L[:, AM, _F["stance_crouch"]] = 0.3 * _bump(phase, 30.0, 12.0)
    ss = np.sum(L**2, axis=2, keepdims=True)
    return L * np.minimum(1.0, np.sqrt(0.9 / np.maximum(ss, 1e-12)))


def _shank_deviation(thigh_dev, drawn_dev, loadings, sd) -> np.ndarray:
    """The shank's deviation from its mean path, with its normative spread (planar covariation).

    Joint deviations drawn per joint (hip, pelvis, knee) would leave the shank, ``thigh - knee``,
    with their summed between-person spread: 7-13 deg, twice the ankle's normative spread in
    mid-stance, where the foot on the floor ties the ankle to the shank (``ankle = -shank +
    foot offset``). Real thigh and knee deviations covary so that the segment elevation angles
    stay near a plane (planar covariation) and the shank is the least variable of them.

    The shank deviation is rebuilt as ``beta * thigh_dev + gamma * e``, ``e`` the part of the
    drawn deviation uncorrelated with the thigh (unit variance), so that over the population

    - the shank's variance is the target: the one that, with the foot offset, gives the
      normative ankle SD during foot flat (no normative shank curve exists, so the same target
      holds over the whole cycle);
    - the knee, ``thigh - shank``, keeps its normative variance: ``cov(thigh, shank) =
      (var thigh + var shank - var knee) / 2`` fixes ``beta``.

    Where both cannot hold (the correlation would exceed 1), the shank's target wins.

    Parameters
    ----------
    thigh_dev, drawn_dev : ndarray, shape (n,)
        Thigh deviation from its mean path, and the shank deviation the joint draws imply
        (``thigh_dev - knee_dev``), deg.
    loadings : ndarray, shape (n, n_vars, n_factors)
        :func:`_loadings` at the samples' phases.
    sd : dict[str, ndarray of shape (n,)]
        Normative SD curves at the samples' phases and speeds.

    Returns
    -------
    ndarray, shape (n,)
        Shank deviation, deg. Linear in the draws, so the mean path is unchanged.
    """
    P, H, K = _VARS.index("PelvisAngles"), _VARS.index("HipAngles"), _VARS.index("KneeAngles")
    Ls = loadings[:, [P, H, K], :]  # (n, 3, n_factors)
    # Population covariance of the three z-scores: shared factors plus unit-variance residuals.
    cov_z = np.einsum("nik,njk->nij", Ls, Ls)
    idx = np.arange(3)
    cov_z[:, idx, idx] = 1.0
    zero = np.zeros_like(sd["HipAngles"])
    a_thigh = np.column_stack([-sd["PelvisAngles"], sd["HipAngles"], zero])
    a_drawn = a_thigh - np.column_stack([zero, zero, sd["KneeAngles"]])
    var_t = np.einsum("ni,nij,nj->n", a_thigh, cov_z, a_thigh)
    var_d = np.einsum("ni,nij,nj->n", a_drawn, cov_z, a_drawn)
    cov_td = np.einsum("ni,nij,nj->n", a_thigh, cov_z, a_drawn)
    sd_ankle = sd["AnkleAngles"]
    var_s = np.maximum(sd_ankle**2 - FOOT_OFFSET_DEG_PER_SD**2, 0.25 * sd_ankle**2)
    beta = (var_t + var_s - sd["KneeAngles"] ** 2) / (2.0 * var_t)
    beta_max = np.sqrt(var_s / var_t)
    beta = np.clip(beta, -beta_max, beta_max)
    gamma = np.sqrt(np.maximum(var_s - beta**2 * var_t, 0.0))
    k = cov_td / var_t
    var_e = np.maximum(var_d - k * cov_td, 1e-12)
    return beta * thigh_dev + gamma * (drawn_dev - k * thigh_dev) / np.sqrt(var_e)


_GRF_KNOTS = np.array([0.0, 0.05, 0.22, 0.5, 0.78, 0.93, 1.0])
_GRF_SPLINE = CubicSpline(
    _GRF_KNOTS,
    np.array(
        [[0, 0.55, 1, 0, 0, 0, 0], [0, 0, 0, 1, 0, 0, 0], [0, 0, 0, 0, 1, 0.55, 0]], float
    ).T,
    bc_type="natural",
)


def vertical_grf_bw(stance_fraction, p1, valley, p2):
    """Vertical GRF (body weights) over stance fraction; zero outside [0, 1].

    Parameters
    ----------
    stance_fraction : ndarray, shape (n,)
    p1, valley, p2 : ndarray, shape (n,)
        Loading peak, midstance valley and push-off peak (BW).
    """
    s = np.asarray(stance_fraction, float)
    inside = (s > 0) & (s < 1)
    b = _GRF_SPLINE(np.clip(s, 0, 1))
    f = b[:, 0] * p1 + b[:, 1] * valley + b[:, 2] * p2
    return np.where(inside, np.maximum(f, 0.0), 0.0)


# insole bladders: (x along foot from heel 0 .. toe 1, y lateral 0 .. medial 1), mbar per BW
_INSOLE_POS = np.array([[0.10, 0.50], [0.70, 0.72], [0.66, 0.28], [0.93, 0.72]])
_INSOLE_GAIN_MBAR_PER_BW = np.array([2000.0, 1900.0, 2000.0, 2300.0])
_INSOLE_SIGMA = np.array([[0.16, 0.22], [0.11, 0.22], [0.11, 0.22], [0.11, 0.22]])


def centre_of_pressure(stance_fraction, heel_off):
    """Centre of pressure (x heel->toe, y lateral->medial), each shape (n,)."""
    s = np.asarray(stance_fraction, float)
    x = 0.06 + 0.54 * _smoothstep((s - 0.15) / (heel_off - 0.15)) + 0.34 * _smoothstep(
        (s - heel_off) / (0.98 - heel_off)
    )
    y = 0.5 - 0.15 * np.exp(-(((s - 0.42) / 0.15) ** 2)) + 0.2 * _smoothstep((s - 0.6) / 0.35)
    return x, y


# --------------------------------------------------------------------------------------------
# the walker


def _knots_at(index: np.ndarray, knot) -> tuple[np.ndarray, np.ndarray]:
    """The random knots at ``index`` and ``index + 1``, each knot drawn once.

    Parameters
    ----------
    index : ndarray of int64, shape (n,)
        Knot numbers (stride or chunk counts).
    knot : callable
        ``knot(a)`` for an int ``a``: a float or an array, the same shape for every ``a``.

    Returns
    -------
    at, after : ndarray, shape (n, ...)
        Picked by indexing from the knots of ``index.min() .. index.max() + 1`` (a Python
        loop per sample was a third of the walker's time at 1 kHz).
    """
    if not index.size:
        return np.empty(0), np.empty(0)
    first = int(index.min())
    values = np.array([knot(a) for a in range(first, int(index.max()) + 2)])
    return values[index - first], values[index - first + 1]


class _Walker:
    """Deterministic generator of samples ``k`` (time ``k * dt``) in chunks."""

    def __init__(self, subject: Subject, profile: SpeedProfile, dt: float,
                 sensor_config: SensorConfig, seed: int) -> None:
        if not isinstance(subject, Subject):
            raise PlantValueError(f"subject: expected a Subject, got {type(subject).__name__}")
        if not isinstance(profile, SpeedProfile):
            raise PlantValueError(
                f"speed_profile: expected a SpeedProfile, got {type(profile).__name__}"
            )
        if not (np.isfinite(dt) and 1e-5 <= dt <= 0.05):
            raise PlantValueError(f"sample period: expected 1e-5..0.05 s, got {dt!r}")
        if int(seed) != seed or seed < 0:
            raise PlantValueError(f"seed: expected an integer >= 0, got {seed!r}")
        self.subject = subject
        self.profile = profile
        self.dt = float(dt)
        self.seed = int(seed)
        self.key = [self.seed, subject.signature_seed, subject.subject_id]
        self.f = np.asarray(subject.factors)
        # The residual curve shapes and insole gains belong to the person, not the recording:
        # drawn from the subject's seeds only, so one person walks alike at every speed and in
        # every recording. Stride-to-stride variation and sensor noise are per recording.
        rng = np.random.default_rng([subject.signature_seed, subject.subject_id, 1])
        n_coef = 2 * _N_RESID + 1
        scale = subject.residual_scale
        self.resid = scale * rng.standard_normal((len(_VARS), n_coef)) / np.sqrt(_N_RESID + 1)
        self.insole_resid = np.exp(0.12 * scale * rng.standard_normal(4))
        self.phi0 = float(np.random.default_rng([*self.key, 5]).random())
        self.size_scale = (subject.body_mass_kg / 72.0) / (subject.leg_length_m / 0.9) ** 2
        self.cad_scale = float(np.exp(0.085 * (-0.5 * self.f[_F["stride_length"]]
                                               + 0.85 * self.f[_F["cadence"]])))
        self.sensors = SensorChain(sensor_config, seed, dt)
        self.chunk_n = max(1, int(round(CHUNK_S / self.dt)))
        self._stride_cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._time_cache: dict[int, float] = {}

    # -- random knots ------------------------------------------------------------------------
    def _stride_knot(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        got = self._stride_cache.get(i)
        if got is None:
            rng = np.random.default_rng([*self.key, 7, i + 2**20])
            df = _STRIDE_FACTOR_SD * rng.standard_normal(len(FACTOR_NAMES))
            dr = _STRIDE_RESID_SD * rng.standard_normal(self.resid.shape) / np.sqrt(_N_RESID + 1)
            got = (df, dr)
            if len(self._stride_cache) > 64:
                self._stride_cache.clear()
            self._stride_cache[i] = got
        return got

    def _time_knot(self, j: int) -> float:
        got = self._time_cache.get(j)
        if got is None:
            rng = np.random.default_rng([*self.key, 3, j])
            got = float(_STRIDE_TIME_CV * rng.standard_normal())
            if len(self._time_cache) > 64:
                self._time_cache.clear()
            self._time_cache[j] = got
        return got

    def stride_rate_hz(self, t):
        """Stride frequency (strides/s) at times ``t``, shape (n,)."""
        v = self.profile.speed_mps(t)
        u = t / CHUNK_S
        j = np.floor(u).astype(np.int64)
        e0, e1 = _knots_at(j, self._time_knot)
        eps = e0 + (e1 - e0) * _smoothstep(u - j)
        return cadence_steps_per_min(v) / 120.0 * self.cad_scale * (1.0 + eps)

    # -- curves --------------------------------------------------------------------------------
    def _params(self, Phi):
        i = np.floor(Phi).astype(np.int64)
        blend = _smoothstep(Phi - i)[:, None]
        df0, df1 = _knots_at(i, lambda a: self._stride_knot(a)[0])
        dr0, dr1 = _knots_at(i, lambda a: self._stride_knot(a)[1])
        f = self.f[None, :] + df0 + (df1 - df0) * blend
        r = self.resid[None] + dr0 + (dr1 - dr0) * blend[:, :, None]
        return f, r

    def evaluate(self, Phi, t, full: bool = True) -> dict:
        """Ground truth at continuous stride counts ``Phi`` and times ``t``, each shape (n,)."""
        subj = self.subject
        phase = 100.0 * (Phi - np.floor(Phi))
        f, r = self._params(Phi)
        amp = np.clip(0.1 * f[:, _F["toe_off_timing"]], -0.4, 0.4)
        pw = np.mod(phase + 100.0 / (2 * np.pi) * amp * np.sin(2 * np.pi * phase / 100.0), 100.0)
        vs = self.profile.speed_mps(t) / np.sqrt(G_MPS2 * subj.leg_length_m)
        mean, sd = normative_curves(pw, vs)
        L = _loadings(pw)
        th = 2 * np.pi * pw / 100.0
        hh = np.arange(1, _N_RESID + 1)[None, :]
        rb = np.hstack([np.ones((pw.size, 1)), np.cos(hh * th[:, None]), np.sin(hh * th[:, None])])
        resid = np.einsum("nvc,nc->nv", r, rb)
        lf = np.einsum("nvk,nk->nv", L, f)
        z = lf + np.sqrt(np.maximum(1.0 - np.sum(L**2, axis=2), 0.0)) * resid
        val = {v: mean[v] + sd[v] * z[:, i] for i, v in enumerate(_VARS)}
        thigh = val["HipAngles"] - val["PelvisAngles"]
        shank_mean = mean["HipAngles"] - mean["PelvisAngles"] - mean["KneeAngles"]
        # Planar covariation: the shank keeps near its path while thigh and knee vary together.
        thigh_dev = thigh - (mean["HipAngles"] - mean["PelvisAngles"])
        drawn_dev = thigh - val["KneeAngles"] - shank_mean
        shank = shank_mean + _shank_deviation(thigh_dev, drawn_dev, L, sd)
        knee = thigh - shank
        out = {"thigh_angle_deg": thigh, "shank_angle_deg": shank}
        if not full:
            return out
        to = toe_off_fraction(vs) * 100.0
        s = pw / to
        stance = s < 1.0
        s = np.where(stance, s, 2.0)
        ho = heel_off_stance_fraction(vs)
        w_ff = _smoothstep((s - 0.06) / 0.10) * (1.0 - _smoothstep((s - ho + 0.05) / 0.12))
        dev_ff = -(shank - shank_mean) + FOOT_OFFSET_DEG_PER_SD * f[:, _F["ankle_offset"]]
        ankle = mean["AnkleAngles"] + w_ff * dev_ff + (1 - w_ff) * (val["AnkleAngles"]
                                                                    - mean["AnkleAngles"])
        mscale = subj.leg_length_m / L_REF_M
        ankle_m = val["AnkleMoment"] * mscale
        knee_m = val["KneeMoment"] * mscale
        p1 = (1.0 + 0.5 * vs) * (1.0 + 0.05 * f[:, _F["loading_response"]])
        p2 = (1.0 + 0.45 * vs) * (1.0 + 0.05 * f[:, _F["push_off_strength"]])
        valley = 0.95 - 0.55 * vs
        grf = vertical_grf_bw(s, p1, valley, p2)
        x, y = centre_of_pressure(np.clip(s, 0, 1), ho)
        d2 = ((x[:, None] - _INSOLE_POS[None, :, 0]) / _INSOLE_SIGMA[None, :, 0]) ** 2 + (
            (y[:, None] - _INSOLE_POS[None, :, 1]) / _INSOLE_SIGMA[None, :, 1]
        ) ** 2
        press = (grf[:, None] * np.exp(-0.5 * d2) * _INSOLE_GAIN_MBAR_PER_BW[None, :]
                 * self.insole_resid[None, :] * self.size_scale)
        po = 1.0 + 0.1 * f[:, _F["push_off_strength"]]
        press[:, 1] *= po
        press[:, 3] *= po
        grf_n = grf * G_MPS2
        arm = subj.leg_length_m / 0.9
        ma, mk = ankle_m / 1000.0, knee_m / 1000.0
        a_musc = np.maximum(ma, 0) / (0.05 * arm)
        ankle_f = grf_n + a_musc + np.maximum(-ma, 0) / (0.04 * arm)
        knee_f = (grf_n + np.maximum(mk, 0) / (0.045 * arm) + np.maximum(-mk, 0) / (0.04 * arm)
                  + 0.4 * a_musc)
        out.update(
            heel_pressure_mbar=press[:, 0],
            meta1_pressure_mbar=press[:, 1],
            meta4_pressure_mbar=press[:, 2],
            toe_pressure_mbar=press[:, 3],
            ankle_angle_deg=ankle,
            ankle_moment_Nmm_per_kg=ankle_m,
            ankle_force_N_per_kg=ankle_f,
            knee_angle_deg=knee,
            knee_moment_Nmm_per_kg=knee_m,
            knee_force_N_per_kg=knee_f,
            grf_bw=grf,
            warped_phase_pct=pw,
        )
        return out

    # -- chunks -----------------------------------------------------------------------------
    def initial_carry(self) -> dict:
        return {"Phi": np.array(self.phi0), "rate": np.array(float(self.stride_rate_hz(
            np.array([0.0]))[0])), "sensors": self.sensors.initial_state()}

    def chunk(self, c: int, carry: dict) -> tuple[np.ndarray, np.ndarray, dict]:
        """Samples of chunk ``c``: (table (n, len(CHANNEL_NAMES) + 3), events, new carry).

        Table columns: CHANNEL_NAMES..., time_s, phase_pct, Phi.
        """
        k = np.arange(c * self.chunk_n, (c + 1) * self.chunk_n, dtype=np.int64)
        t = k * self.dt
        rate = self.stride_rate_hz(t)
        if c == 0:
            inc = np.concatenate(([0.0], 0.5 * (rate[1:] + rate[:-1]) * self.dt))
            Phi = float(carry["Phi"]) + np.cumsum(inc)
            prev_floor = np.floor(Phi[0])
        else:
            prev_rate = np.concatenate(([float(carry["rate"])], rate[:-1]))
            Phi = float(carry["Phi"]) + np.cumsum(0.5 * (rate + prev_rate) * self.dt)
            prev_floor = np.floor(float(carry["Phi"]))
        fl = np.floor(Phi)
        events = (np.diff(np.concatenate(([prev_floor], fl))) > 0).astype(np.int8)
        truth = self.evaluate(Phi, t)
        h = 1e-3
        plus = self.evaluate(Phi + rate * h, t + h, full=False)
        minus = self.evaluate(Phi - rate * h, t - h, full=False)
        truth["shank_velocity_dps"] = (plus["shank_angle_deg"] - minus["shank_angle_deg"]) / (2 * h)
        truth["thigh_velocity_dps"] = (plus["thigh_angle_deg"] - minus["thigh_angle_deg"]) / (2 * h)
        obs = np.column_stack([truth[name] for name in OBSERVED_CHANNELS])
        meas, sens = self.sensors.apply(obs, k, c, carry["sensors"])
        lat = np.column_stack([truth[name] for name in LATENT_CHANNELS])
        torque = load_torque_Nm(truth["ankle_moment_Nmm_per_kg"], self.subject.body_mass_kg)
        table = np.column_stack([meas, lat, torque, t, 100.0 * (Phi - fl), Phi])
        new = {"Phi": np.array(Phi[-1]), "rate": np.array(rate[-1]), "sensors": sens}
        return table, events, new


def _check_duration(duration_s) -> float:
    if not (isinstance(duration_s, (int, float)) and np.isfinite(duration_s) and duration_s > 0):
        raise PlantValueError(f"duration_s: expected a finite number > 0 s, got {duration_s!r}")
    return float(duration_s)


def _run_walker(walker: _Walker, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The first ``n`` samples of a walker, chunk by chunk.

    Returns
    -------
    table : ndarray, shape (n, len(CHANNEL_NAMES) + 3)
        :data:`CHANNEL_NAMES`, then time (s), phase (%) and the continuous stride count.
    events : ndarray, shape (n,)
        1 at heel strikes.
    """
    tables, events = [], []
    carry = walker.initial_carry()
    c = 0
    while c * walker.chunk_n < n:
        tab, ev, carry = walker.chunk(c, carry)
        tables.append(tab)
        events.append(ev)
        c += 1
    return np.vstack(tables)[:n], np.concatenate(events)[:n]


def simulate_walk(subject: Subject, speed_profile: SpeedProfile, duration_s: float,
                  sample_rate_hz: float = 100.0, sensor_config: SensorConfig | None = None,
                  seed: int = 0) -> Recording:
    """Simulate one recording of a walking subject.

    Parameters
    ----------
    subject : Subject
    speed_profile : SpeedProfile
    duration_s : float
        Length (> 0 s); samples at ``k / sample_rate_hz`` for ``k * dt < duration_s``.
    sample_rate_hz : float
        Output rate, 20..100000 Hz.
    sensor_config : SensorConfig, optional
        Default ``SensorConfig()`` (realistic noise); ``SensorConfig.ideal()`` for none.
    seed : int
        Recording seed (stride variability and sensor noise).

    Returns
    -------
    Recording
        ``data`` shape (n, 15): :data:`CHANNEL_NAMES` (8 observed, 6 latent, load torque);
        ``phase_pct`` ground-truth phase; ``gait_event`` 1 at heel strikes.
    """
    duration_s = _check_duration(duration_s)
    if not (isinstance(sample_rate_hz, (int, float)) and 20.0 <= sample_rate_hz <= 1e5):
        raise PlantValueError(f"sample_rate_hz: expected 20..1e5 Hz, got {sample_rate_hz!r}")
    cfg = SensorConfig() if sensor_config is None else sensor_config
    walker = _Walker(subject, speed_profile, 1.0 / sample_rate_hz, cfg, seed)
    table, ev = _run_walker(walker, int(np.ceil(duration_s * sample_rate_hz - 1e-9)))
    nc = len(CHANNEL_NAMES)
    return Recording(
        time_s=table[:, nc],
        data=table[:, :nc],
        channel_names=CHANNEL_NAMES,
        gait_event=ev,
        phase_pct=table[:, nc + 1],
        source=f"plant_models.gait subject {subject.subject_id}, {speed_profile.describe()}",
        metadata={
            "subject": subject.to_dict(),
            "speed_profile": speed_profile.describe(),
            "sensor_config": cfg.to_dict(),
            "seed": int(seed),
            "sample_rate_hz": float(sample_rate_hz),
        },
    )


def _same_carry(a: dict, b: dict) -> bool:
    """Whether two chunk carries (:meth:`_Walker.chunk`) are the same state (NaN = NaN)."""
    def same(x, y) -> bool:
        return np.array_equal(x, y, equal_nan=True)

    return (same(a["Phi"], b["Phi"]) and same(a["rate"], b["rate"])
            and a["sensors"].keys() == b["sensors"].keys()
            and all(same(a["sensors"][k], b["sensors"][k]) for k in a["sensors"]))


def _chunk_rows(walker: _Walker, chunk: int, carry: dict,
                n_columns: int) -> tuple[np.ndarray, np.ndarray, dict]:
    """Chunk ``chunk``'s first ``n_columns`` columns (read-only, shape (chunk_n, n_columns)),
    its events and the next carry."""
    table, events, carry_next = walker.chunk(chunk, carry)
    values = np.ascontiguousarray(table[:, :n_columns])
    values.flags.writeable = False  # advance() hands out its rows
    return values, events, carry_next


class _ChunkThread:
    """One walker chunk computed on a background thread (:class:`GaitStream` prefetch).

    The walker is used by this thread alone until :meth:`result` or :meth:`join` returns:
    the stream reads only finished chunks meanwhile.
    """

    def __init__(self, walker: _Walker, chunk: int, carry: dict, n_columns: int) -> None:
        self.chunk = chunk
        self.carry = carry
        self._out: tuple | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, args=(walker, n_columns),
                                        daemon=True, name=f"gait chunk {chunk}")
        self._thread.start()

    def _run(self, walker: _Walker, n_columns: int) -> None:
        try:
            self._out = _chunk_rows(walker, self.chunk, self.carry, n_columns)
        except BaseException as exc:  # noqa: BLE001 - raised again by result()
            self._error = exc

    def join(self) -> None:
        self._thread.join()

    def result(self) -> tuple[np.ndarray, np.ndarray, dict]:
        """The chunk (waits for the thread); its error, if it failed."""
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._out


@dataclass
class GaitStream:
    """Causal sample-by-sample gait source (for the GaitSource FMU).

    Generates internally one chunk (:data:`CHUNK_S` seconds) at a time; :meth:`step` returns
    the next sample as a dict with every channel of :data:`CHANNEL_NAMES` plus ``time_s``,
    ``phase_pct`` and ``gait_event``. Identical to :func:`simulate_walk` with
    ``sample_rate_hz = 1 / sample_period_s`` and the same other arguments.

    With ``prefetch=True`` the next chunk is computed on a background thread while the
    current one is read, so no step waits for a whole chunk (at 1 kHz that wait was 20-40 ms,
    once a second). The samples are the same; :meth:`close` waits for the thread.

    :meth:`precompute` computes the chunks up to a time at once (for a run whose length is
    known, before it starts): a step then only switches to a finished chunk, and no thread
    competes with the steps. The samples are the same.
    """

    subject: Subject
    speed_profile: SpeedProfile
    sample_period_s: float = 0.001
    sensor_config: SensorConfig | None = None
    seed: int = 0
    prefetch: bool = False
    _walker: _Walker = field(init=False, repr=False)

    def __post_init__(self) -> None:
        cfg = SensorConfig() if self.sensor_config is None else self.sensor_config
        self._walker = _Walker(self.subject, self.speed_profile, self.sample_period_s, cfg,
                               self.seed)
        self._names = (*CHANNEL_NAMES, "time_s", "phase_pct")
        self._ahead: _ChunkThread | None = None
        # Chunks computed by precompute(): chunk -> (carry at its start, values (n, columns),
        # events, carry after it).
        self._ready: dict[int, tuple[dict, np.ndarray, np.ndarray, dict]] = {}
        self._restore(0, 0, self._walker.initial_carry())

    def _restore(self, chunk: int, pos: int, carry_start: dict) -> None:
        self.close()
        ready = self._ready.get(chunk)
        if ready is not None and _same_carry(ready[0], carry_start):
            computed = ready[1:]
        else:
            computed = _chunk_rows(self._walker, chunk, carry_start, len(self._names))
        self._use(chunk, carry_start, computed)
        self._pos = pos

    def _use(self, chunk: int, carry_start: dict,
             computed: tuple[np.ndarray, np.ndarray, dict]) -> None:
        """Make ``computed`` (from :func:`_chunk_rows`) the current chunk."""
        self._chunk = chunk
        self._carry_start = carry_start
        self._rows, self._events, self._carry_next = computed
        if self.prefetch and chunk + 1 not in self._ready:
            self._ahead = _ChunkThread(self._walker, chunk + 1, self._carry_next,
                                       len(self._names))

    def _next_chunk(self) -> None:
        ahead, self._ahead = self._ahead, None
        if ahead is None:
            self._restore(self._chunk + 1, 0, self._carry_next)
            return
        self._use(ahead.chunk, ahead.carry, ahead.result())
        self._pos = 0

    def precompute(self, until_s: float) -> int:
        """Compute every chunk after the current one up to the sample at ``until_s`` now.

        Parameters
        ----------
        until_s : float
            Simulated time (s) the precomputed samples reach (finite; at most the current
            chunk: nothing to do).

        Returns
        -------
        int
            How many chunks were computed. They are kept for the stream's life (a restored
            state reuses them): ``8 * len(row_names)`` bytes per sample, 136 kB per second
            of walk at 1 kHz.
        """
        until_s = float(until_s)
        if not math.isfinite(until_s):
            raise PlantValueError(f"until_s: expected a finite time (s), got {until_s!r}")
        ahead, self._ahead = self._ahead, None
        if ahead is not None:  # the next chunk, being computed on the thread: keep it
            self._ready[ahead.chunk] = (ahead.carry, *ahead.result())
        last = int(math.floor(until_s / self.sample_period_s + 1e-9)) // self._walker.chunk_n
        n_columns = len(self._names)
        carry, chunk, done = self._carry_next, self._chunk + 1, 0
        while chunk <= last:
            if chunk not in self._ready:
                self._ready[chunk] = (carry, *_chunk_rows(self._walker, chunk, carry,
                                                          n_columns))
                done += 1
            carry = self._ready[chunk][3]
            chunk += 1
        return done

    def close(self) -> None:
        """Wait for a chunk being computed ahead, if any (the stream stays usable)."""
        ahead, self._ahead = self._ahead, None
        if ahead is not None:
            ahead.join()

    def step(self) -> dict[str, float]:
        """Return the next sample (and advance)."""
        row, event = self.advance(1)
        out = dict(zip(self._names, row.tolist(), strict=True))
        out["gait_event"] = event
        return out

    @property
    def row_names(self) -> tuple[str, ...]:
        """Names of the values of a row of :meth:`advance`: CHANNEL_NAMES, time_s, phase_pct."""
        return self._names

    def advance(self, n_samples: int) -> tuple[np.ndarray, int]:
        """Advance by ``n_samples`` (>= 1) and return the last one as a row, without a dict.

        Returns
        -------
        row : ndarray, shape (len(row_names),)
            The last sample's values, in :attr:`row_names` order (a read-only view of the
            chunk: no copy per step).
        gait_event : int
            1 if a heel strike fell on any of the samples, else 0.
        """
        event = 0
        for _ in range(n_samples):
            if self._pos >= self._walker.chunk_n:
                self._next_chunk()
            if self._events[self._pos]:
                event = 1
            self._pos += 1
        return self._rows[self._pos - 1], event

    def get_state(self) -> dict:
        """Snapshot: dict of numpy arrays / floats; :meth:`set_state` restores it exactly."""
        cs = self._carry_start
        return {
            "chunk": np.array(self._chunk),
            "pos": np.array(self._pos),
            "Phi": np.array(cs["Phi"], dtype=float),
            "rate": np.array(cs["rate"], dtype=float),
            **{f"sensors_{k}": np.array(v, dtype=float) for k, v in cs["sensors"].items()},
        }

    def set_state(self, state: dict) -> None:
        """Restore a snapshot from :meth:`get_state`."""
        try:
            carry = {
                "Phi": np.array(state["Phi"], dtype=float),
                "rate": np.array(state["rate"], dtype=float),
                "sensors": {k: np.array(state[f"sensors_{k}"], dtype=float)
                            for k in ("lag_y", "imu_tick", "imu_held")},
            }
            self._restore(int(state["chunk"]), int(state["pos"]), carry)
        except KeyError as exc:
            raise PlantValueError(f"state: missing key {exc}") from None
