"""Model files: a versioned ``.npz`` of arrays plus a JSON header, read with allow_pickle=False.

A model file may come from anywhere, so loading validates everything: the header's format and
version, every array's presence, dtype, shape and finiteness, and that the covariance is
symmetric positive definite.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from pip_model.basis import VonMisesBasis
from pip_model.cadence_prior import CadencePrior
from pip_model.config import PIPConfig
from pip_model.errors import PIPError, PIPFileError, PIPValueError
from pip_model.phase import PhaseLookupTable
from pip_model.unknown_cadence import UnknownCadence

FORMAT_NAME = "pipcosim-pip-model"
FORMAT_VERSION = 1
LOOKUP_FIELDS = ("table_pct", "distance", "spread_pct", "lower", "upper", "scale")
"""A phase lookup table's arrays (its attributes ``<field>_``), stored as ``<prefix>_<field>``."""
ARRAYS = (
    "weight_mean",
    "weight_cov",
    "noise_var",
    *(f"lookup_{f}" for f in LOOKUP_FIELDS),
    "phase_rate_range_pct_per_s",
)
FALLBACK_PREFIX = "fallback_lookup"
CADENCE_ARRAYS = ("cadence_weight_slope", "cadence_log_duration")
"""The cadence prior (:class:`pip_model.cadence_prior.CadencePrior`): slope and ``[reference,
lowest, highest]`` log stride duration; both or neither."""
UNKNOWN_CADENCE_ARRAYS = ("unknown_cadence_cov", "unknown_cadence_cross", "unknown_cadence_var")
"""The prior before a person's stride is measured (:class:`pip_model.unknown_cadence.
UnknownCadence`): all three or none, only with the cadence prior. A file without them (older
ones, or a pooled covariance) starts from ``weight_cov``, as if the cadence were known."""
OPTIONAL_ARRAYS = ("observed_limits", *(f"{FALLBACK_PREFIX}_{f}" for f in LOOKUP_FIELDS),
                   *CADENCE_ARRAYS, *UNKNOWN_CADENCE_ARRAYS)
"""Arrays newer builds write; a file without them loads with the feature they serve off
(``observed_limits``: the online frozen-input check; ``fallback_lookup_*``: the
``[channels] phase_fallback`` table, which the file's config must then not name;
``cadence_*``: the prior that follows the cadence, which a file whose config has
``cadence_prior`` on may lack when its training cycles had one cadence only)."""


def _lookup_arrays(prefix: str, lookup: PhaseLookupTable) -> dict[str, np.ndarray]:
    """A lookup table's arrays under ``prefix``."""
    return {f"{prefix}_{f}": getattr(lookup, f + "_") for f in LOOKUP_FIELDS}


def _lookup_shapes(prefix: str, grid: tuple[int, int]) -> dict[str, tuple[int, ...]]:
    """The expected shape of each of a lookup table's arrays."""
    per_cell = ("table_pct", "distance", "spread_pct")  # the others: (angle, velocity) pairs
    return {f"{prefix}_{f}": grid if f in per_cell else (2,) for f in LOOKUP_FIELDS}


def save_model(model, path: str | Path) -> Path:
    """Write a fitted model; the file is replaced atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "config": model.config.to_dict(),
        "basis": {"n_basis": model.basis_.n_basis, "kappa": model.basis_.kappa},
        "mean_cycle_duration_s": model.mean_cycle_duration_s_,
        "sample_period_s": model.sample_period_s_,
        "channels": list(model.channel_names),
        "report": model.report_.to_dict() if hasattr(model, "report_") else {},
    }
    arrays = {
        "weight_mean": model.weight_mean_,
        "weight_cov": model.weight_cov_,
        "noise_var": model.noise_var_,
        **_lookup_arrays("lookup", model.lookup_),
        "phase_rate_range_pct_per_s": model.phase_rate_range_pct_per_s_,
    }
    if getattr(model, "observed_limits_", None) is not None:
        arrays["observed_limits"] = model.observed_limits_
    if getattr(model, "fallback_lookup_", None) is not None:
        arrays.update(_lookup_arrays(FALLBACK_PREFIX, model.fallback_lookup_))
    cadence = getattr(model, "cadence_prior_", None)
    if cadence is not None:
        arrays.update(cadence_weight_slope=cadence.slope,
                      cadence_log_duration=cadence.as_array())
    unknown = getattr(model, "unknown_cadence_", None)
    if unknown is not None:
        arrays.update(unknown_cadence_cov=unknown.cov, unknown_cadence_cross=unknown.cross,
                      unknown_cadence_var=np.array([unknown.var]))
    tmp = path.with_name(path.name + ".tmp.npz")
    header_bytes = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    np.savez(
        tmp, header_json=header_bytes, **{k: np.asarray(v, dtype=float) for k, v in arrays.items()}
    )
    tmp.replace(path)
    return path


def _symmetric(a: np.ndarray) -> bool:
    """Whether a square matrix is symmetric to rounding."""
    return bool(np.allclose(a, a.T, rtol=1e-10, atol=1e-12 * np.abs(a).max()))


def _fail(path: Path, problem: str) -> PIPFileError:
    return PIPFileError(f"{path}: not a valid PIP model file: {problem}")


def load_model(path: str | Path):
    """Load and validate a model file; raises :class:`PIPFileError` naming the problem."""
    from pip_model.primitive import PeriodicInteractionPrimitive

    path = Path(path)
    if not path.is_file():
        raise PIPFileError(f"model file not found: {path}")
    if not zipfile.is_zipfile(path):
        raise _fail(path, "not an .npz archive (no zip signature; truncated or another format?)")
    try:
        with np.load(path, allow_pickle=False) as npz:
            names = set(npz.files)
            if "header_json" not in names:
                raise _fail(path, "no 'header_json' entry (a foreign .npz?)")
            missing = [a for a in ARRAYS if a not in names]
            if missing:
                raise _fail(path, f"missing arrays {missing}")
            header_raw = npz["header_json"]
            arrays = {a: npz[a] for a in ARRAYS + OPTIONAL_ARRAYS if a in names}
    except PIPFileError:
        raise
    except ValueError as exc:
        if "pickle" in str(exc).lower():
            raise _fail(path, "it contains pickled (object) arrays, which are never loaded") from (
                None
            )
        raise _fail(path, f"cannot read it as .npz ({type(exc).__name__}: {exc})") from None
    except (zipfile.BadZipFile, OSError, EOFError, KeyError) as exc:
        raise _fail(path, f"cannot read it as .npz ({type(exc).__name__}: {exc})") from None
    if header_raw.dtype != np.uint8 or header_raw.ndim != 1:
        raise _fail(path, "header_json is not a byte array")
    try:
        header = json.loads(header_raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise _fail(path, f"header is not JSON ({exc})") from None
    found_format = header.get("format") if isinstance(header, dict) else None
    if found_format != FORMAT_NAME:
        raise _fail(path, f"header format is {found_format!r}, expected {FORMAT_NAME!r}")
    if header.get("version") != FORMAT_VERSION:
        raise _fail(
            path, f"format version {header.get('version')!r}; this build reads {FORMAT_VERSION}"
        )
    try:
        config = PIPConfig.from_dict(header["config"])
        basis = VonMisesBasis(int(header["basis"]["n_basis"]), float(header["basis"]["kappa"]))
        mean_duration = float(header["mean_cycle_duration_s"])
        sample_period = float(header["sample_period_s"])
    except (PIPError, KeyError, TypeError) as exc:
        raise _fail(path, f"bad header ({type(exc).__name__}: {exc})") from None
    n_c = len(config.channel_names)
    n_w = n_c * basis.n_basis
    e, f = config.lookup_shape
    expected = {
        "weight_mean": (n_w,),
        "weight_cov": (n_w, n_w),
        "noise_var": (n_c,),
        **_lookup_shapes("lookup", (e, f)),
        "phase_rate_range_pct_per_s": (2,),
        "observed_limits": (2, len(config.observed)),
        **_lookup_shapes(FALLBACK_PREFIX, (e, f)),
        "cadence_weight_slope": (n_w,),
        "cadence_log_duration": (3,),
        "unknown_cadence_cov": (n_w, n_w),
        "unknown_cadence_cross": (n_w,),
        "unknown_cadence_var": (1,),
    }
    fallback_found = [a for a in _lookup_shapes(FALLBACK_PREFIX, (e, f)) if a in arrays]
    if config.phase_fallback and len(fallback_found) < len(LOOKUP_FIELDS):
        raise _fail(path, f"the config names a fallback phase pair {list(config.phase_fallback)} "
                          f"but the file has {len(fallback_found)} of its "
                          f"{len(LOOKUP_FIELDS)} lookup arrays")
    if fallback_found and not config.phase_fallback:
        raise _fail(path, "it has fallback lookup arrays but its config names no "
                          "[channels] phase_fallback")
    cadence_found = [a for a in CADENCE_ARRAYS if a in arrays]
    if cadence_found and len(cadence_found) < len(CADENCE_ARRAYS):
        raise _fail(path, f"it has {cadence_found} of the cadence prior's arrays "
                          f"{list(CADENCE_ARRAYS)}: both or neither")
    unknown_found = [a for a in UNKNOWN_CADENCE_ARRAYS if a in arrays]
    if unknown_found and (len(unknown_found) < len(UNKNOWN_CADENCE_ARRAYS) or not cadence_found):
        raise _fail(path, f"it has {unknown_found} of the unknown-cadence prior's arrays "
                          f"{list(UNKNOWN_CADENCE_ARRAYS)}: all or none, and only with the "
                          f"cadence prior's {list(CADENCE_ARRAYS)}")
    if cadence_found and not config.cadence_prior:
        raise _fail(path, "it has cadence prior arrays but its config has [model] "
                          "cadence_prior off")
    for name, shape in expected.items():
        if name not in arrays:  # an optional array (checked present above otherwise)
            continue
        arr = arrays[name]
        if arr.dtype.kind != "f":
            raise _fail(path, f"{name} has dtype {arr.dtype}, expected float")
        if arr.shape != shape:
            raise _fail(path, f"{name} has shape {arr.shape}, expected {shape}")
        if not np.all(np.isfinite(arr)):
            raise _fail(path, f"{name} contains NaN or Inf")
    cov = arrays["weight_cov"]
    if not _symmetric(cov):
        raise _fail(path, "weight_cov is not symmetric")
    try:
        np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        raise _fail(path, "weight_cov is not positive definite") from None
    cadence = None
    if cadence_found:
        ref, lo, hi = (float(v) for v in arrays["cadence_log_duration"])
        if not lo <= ref <= hi:
            raise _fail(path, f"cadence_log_duration: expected lowest <= reference <= highest, "
                              f"got {[ref, lo, hi]}")
        cadence = CadencePrior(arrays["cadence_weight_slope"], ref, (lo, hi))
    unknown = None
    if unknown_found:
        p0 = arrays["unknown_cadence_cov"]
        if not _symmetric(p0):
            raise _fail(path, "unknown_cadence_cov is not symmetric")
        unknown = UnknownCadence(p0, arrays["unknown_cadence_cross"],
                                 float(arrays["unknown_cadence_var"][0]))
        try:
            unknown.observation()
        except PIPValueError as exc:
            raise _fail(path, str(exc)) from None
    if np.any(arrays["noise_var"] <= 0) or mean_duration <= 0 or not sample_period > 0:
        raise _fail(path, "noise variances and cycle duration must be positive")
    limits = arrays.get("observed_limits")
    if limits is not None and np.any(limits[0] > limits[1]):
        raise _fail(path, "observed_limits: a channel's lowest value exceeds its highest")
    for prefix in ("lookup", FALLBACK_PREFIX) if config.phase_fallback else ("lookup",):
        if np.any(arrays[f"{prefix}_upper"] <= arrays[f"{prefix}_lower"]) or np.any(
            arrays[f"{prefix}_scale"] <= 0
        ):
            raise _fail(path, f"{prefix} grid bounds or scale are invalid")
    model = PeriodicInteractionPrimitive(config)
    model.basis_ = basis
    model.weight_mean_ = arrays["weight_mean"]
    model.weight_cov_ = cov
    model.cadence_prior_ = cadence
    model.unknown_cadence_ = unknown
    model.noise_var_ = arrays["noise_var"]
    model.lookup_ = _load_lookup(arrays, "lookup", (e, f))
    model.fallback_lookup_ = (
        _load_lookup(arrays, FALLBACK_PREFIX, (e, f)) if config.phase_fallback else None
    )
    model.mean_cycle_duration_s_ = mean_duration
    model.sample_period_s_ = sample_period
    model.phase_rate_range_pct_per_s_ = arrays["phase_rate_range_pct_per_s"]
    model.observed_limits_ = limits
    model.header_ = header
    return model


def _load_lookup(arrays: dict, prefix: str, grid: tuple[int, int]) -> PhaseLookupTable:
    """A lookup table from its validated arrays."""
    lookup = PhaseLookupTable(*grid)
    lookup.set_table(*(arrays[f"{prefix}_{f}"]
                       for f in ("lower", "upper", "scale", "table_pct", "distance", "spread_pct")))
    return lookup
