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
from pip_model.config import PIPConfig
from pip_model.errors import PIPError, PIPFileError
from pip_model.phase import PhaseLookupTable

FORMAT_NAME = "pipcosim-pip-model"
FORMAT_VERSION = 1
ARRAYS = (
    "weight_mean",
    "weight_cov",
    "noise_var",
    "lookup_table_pct",
    "lookup_distance",
    "lookup_spread_pct",
    "lookup_lower",
    "lookup_upper",
    "lookup_scale",
    "phase_rate_range_pct_per_s",
)
OPTIONAL_ARRAYS = ("observed_limits",)
"""Arrays newer builds write; a file without them loads with the feature they serve off
(``observed_limits``: the online frozen-input check)."""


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
    lk = model.lookup_
    arrays = {
        "weight_mean": model.weight_mean_,
        "weight_cov": model.weight_cov_,
        "noise_var": model.noise_var_,
        "lookup_table_pct": lk.table_pct_,
        "lookup_distance": lk.distance_,
        "lookup_spread_pct": lk.spread_pct_,
        "lookup_lower": lk.lower_,
        "lookup_upper": lk.upper_,
        "lookup_scale": lk.scale_,
        "phase_rate_range_pct_per_s": model.phase_rate_range_pct_per_s_,
    }
    if getattr(model, "observed_limits_", None) is not None:
        arrays["observed_limits"] = model.observed_limits_
    tmp = path.with_name(path.name + ".tmp.npz")
    header_bytes = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    np.savez(
        tmp, header_json=header_bytes, **{k: np.asarray(v, dtype=float) for k, v in arrays.items()}
    )
    tmp.replace(path)
    return path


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
        "lookup_table_pct": (e, f),
        "lookup_distance": (e, f),
        "lookup_spread_pct": (e, f),
        "lookup_lower": (2,),
        "lookup_upper": (2,),
        "lookup_scale": (2,),
        "phase_rate_range_pct_per_s": (2,),
        "observed_limits": (2, len(config.observed)),
    }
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
    if not np.allclose(cov, cov.T, rtol=1e-10, atol=1e-12 * np.abs(cov).max()):
        raise _fail(path, "weight_cov is not symmetric")
    try:
        np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        raise _fail(path, "weight_cov is not positive definite") from None
    if np.any(arrays["noise_var"] <= 0) or mean_duration <= 0 or not sample_period > 0:
        raise _fail(path, "noise variances and cycle duration must be positive")
    limits = arrays.get("observed_limits")
    if limits is not None and np.any(limits[0] > limits[1]):
        raise _fail(path, "observed_limits: a channel's lowest value exceeds its highest")
    if np.any(arrays["lookup_upper"] <= arrays["lookup_lower"]) or np.any(
        arrays["lookup_scale"] <= 0
    ):
        raise _fail(path, "lookup grid bounds or scale are invalid")
    model = PeriodicInteractionPrimitive(config)
    model.basis_ = basis
    model.weight_mean_ = arrays["weight_mean"]
    model.weight_cov_ = cov
    model.noise_var_ = arrays["noise_var"]
    lookup = PhaseLookupTable(e, f)
    lookup.set_table(
        arrays["lookup_lower"],
        arrays["lookup_upper"],
        arrays["lookup_scale"],
        arrays["lookup_table_pct"],
        arrays["lookup_distance"],
        arrays["lookup_spread_pct"],
    )
    model.lookup_ = lookup
    model.mean_cycle_duration_s_ = mean_duration
    model.sample_period_s_ = sample_period
    model.phase_rate_range_pct_per_s_ = arrays["phase_rate_range_pct_per_s"]
    model.observed_limits_ = limits
    model.header_ = header
    return model
