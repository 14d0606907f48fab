"""Model files: a versioned ``.npz`` of arrays plus a JSON header, read with allow_pickle=False.

A model file may come from anywhere, so loading validates everything: the header's format and
version, every array's presence, dtype, shape and finiteness, and that the covariance is
symmetric positive definite.
"""

from __future__ import annotations

import json
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pip_model.basis import VonMisesBasis
from pip_model.cadence_prior import CadencePrior
from pip_model.checks import check_integer, check_number, is_integer
from pip_model.config import MAX_N_BASIS, PIPConfig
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
MAX_HEADER_BYTES = 16 * 2**20
"""Largest JSON header read (the demo's is a few kB)."""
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
    """Write a fitted model; the file is replaced atomically.

    The model is first put through the loader's checks: a model the loader would refuse (a
    fit overflowed by extreme values, say) raises :class:`PIPValueError` and nothing is
    written.
    """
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
    arrays = {k: np.asarray(v, dtype=float) for k, v in arrays.items()}
    header_text = json.dumps(header)
    _check_before_writing(model, path, json.loads(header_text), arrays)
    tmp = path.with_name(path.name + ".tmp.npz")
    header_bytes = np.frombuffer(header_text.encode("utf-8"), dtype=np.uint8)
    np.savez(tmp, header_json=header_bytes, **arrays)
    tmp.replace(path)
    return path


def _check_before_writing(model, path: Path, header: dict, arrays: dict) -> None:
    """Run the loader's checks on what :func:`save_model` is about to write; raises
    :class:`PIPValueError` naming the problem and the channels whose fitted values are not
    finite (extreme values in their recordings, such as 1e300, overflow the fit)."""

    def fail(problem: str) -> PIPValueError:
        b = model.basis_.n_basis
        # The channels' own parameters (the covariance's jitter spreads one channel's overflow
        # over every diagonal entry).
        bad = [name for c, name in enumerate(model.channel_names)
               if not (np.isfinite(model.noise_var_[c])
                       and np.all(np.isfinite(model.weight_mean_[c * b : (c + 1) * b])))]
        cause = (f"; the fit of {bad} is not finite: extreme values (such as 1e300) in their "
                 f"recordings?" if bad else "")
        return PIPValueError(f"{path}: the fitted model fails the model file's checks, so it "
                             f"is not written: {problem}{cause}")

    _build_model(_parse_header(header, fail), arrays, fail)


def _check_ranges(arrays: dict, fail: Callable[[str], Exception]) -> None:
    """Refuse arrays whose values cannot be a fitted model's: phases outside 0..100 %, negative
    distances, spreads or noise variances, a non-positive phase-rate range (the grids' bounds
    and scales and the observed channels' training range are checked where they are read).

    Parameters
    ----------
    arrays : dict of str to ndarray
        The file's arrays, shapes and finiteness checked already.
    """
    def at_least(name: str, low: float, strict: bool = False) -> None:
        a = arrays.get(name)
        if a is not None and (np.any(a <= low) if strict else np.any(a < low)):
            raise fail(f"{name}: expected values {'>' if strict else '>='} {low:g}, got "
                       f"{float(a.min())!r}")

    for prefix in ("lookup", FALLBACK_PREFIX):
        table = arrays.get(f"{prefix}_table_pct")
        if table is not None and (table.min() < 0.0 or table.max() > 100.0):
            raise fail(f"{prefix}_table_pct: expected phases in [0, 100] %, got "
                       f"{float(table.min())!r}..{float(table.max())!r}")
        at_least(f"{prefix}_distance", 0.0)
        at_least(f"{prefix}_spread_pct", 0.0)
    at_least("noise_var", 0.0, strict=True)
    lo, hi = (float(v) for v in arrays["phase_rate_range_pct_per_s"])
    if not 0.0 < lo <= hi:
        raise fail(f"phase_rate_range_pct_per_s: expected 0 < lowest <= highest, got "
                   f"{[lo, hi]}")


def _symmetric(a: np.ndarray) -> bool:
    """Whether a square matrix is symmetric to rounding."""
    return bool(np.allclose(a, a.T, rtol=1e-10, atol=1e-12 * np.abs(a).max()))


def _fail(path: Path, problem: str) -> PIPFileError:
    return PIPFileError(f"{path}: not a valid PIP model file: {problem}")


@dataclass(frozen=True)
class _Header:
    """A model header's validated contents and the shape each array must have."""

    raw: dict
    config: PIPConfig
    basis: VonMisesBasis
    mean_duration_s: float
    sample_period_s: float
    shapes: dict[str, tuple[int, ...]]


def _parse_header(header, fail: Callable[[str], Exception]) -> _Header:
    """Check a model header (strict types, finite values in range) and derive every array's
    expected shape from its config; raises ``fail(problem)``."""
    found_format = header.get("format") if isinstance(header, dict) else None
    if found_format != FORMAT_NAME:
        raise fail(f"header format is {found_format!r}, expected {FORMAT_NAME!r}")
    version = header.get("version")
    if not (is_integer(version) and version == FORMAT_VERSION):
        raise fail(f"format version {version!r}; this build reads {FORMAT_VERSION}")
    try:
        for key in ("config", "basis"):
            if not isinstance(header.get(key), dict):
                raise PIPValueError(f"{key}: expected a table, got {header.get(key)!r}")
        config = PIPConfig.from_dict(header["config"])
        n_basis, kappa = header["basis"].get("n_basis"), header["basis"].get("kappa")
        check_integer("basis.n_basis", n_basis, 2, MAX_N_BASIS)
        if n_basis != config.n_basis:
            raise PIPValueError(f"basis.n_basis: expected the config's n_basis "
                                f"{config.n_basis}, got {n_basis!r}")
        check_number("basis.kappa", kappa, 0.0, low_open=True)
        basis = VonMisesBasis(int(n_basis), float(kappa))
        for key in ("mean_cycle_duration_s", "sample_period_s"):
            check_number(key, header.get(key), 0.0, low_open=True, unit="s")
    except PIPError as exc:
        raise fail(f"bad header ({exc})") from None
    n_c = len(config.channel_names)
    n_w = n_c * basis.n_basis
    grid = config.lookup_shape
    shapes = {
        "weight_mean": (n_w,),
        "weight_cov": (n_w, n_w),
        "noise_var": (n_c,),
        **_lookup_shapes("lookup", grid),
        "phase_rate_range_pct_per_s": (2,),
        "observed_limits": (2, len(config.observed)),
        **_lookup_shapes(FALLBACK_PREFIX, grid),
        "cadence_weight_slope": (n_w,),
        "cadence_log_duration": (3,),
        "unknown_cadence_cov": (n_w, n_w),
        "unknown_cadence_cross": (n_w,),
        "unknown_cadence_var": (1,),
    }
    return _Header(header, config, basis, float(header["mean_cycle_duration_s"]),
                   float(header["sample_period_s"]), shapes)


def _npy_header(fp, name: str, fail: Callable[[str], Exception]
                ) -> tuple[tuple[int, ...], np.dtype]:
    """The shape and dtype an ``.npy`` member declares, read from its header alone (no data)."""
    version = np.lib.format.read_magic(fp)
    if version == (1, 0):
        shape, _, dtype = np.lib.format.read_array_header_1_0(fp)
    elif version == (2, 0):
        shape, _, dtype = np.lib.format.read_array_header_2_0(fp)
    else:
        raise fail(f"{name}: .npy format version {version} is not read")
    return shape, dtype


def _read_member(zf: zipfile.ZipFile, name: str, shape: tuple[int, ...], kind: str,
                 fail: Callable[[str], Exception]) -> np.ndarray:
    """One array of the archive, its declared dtype kind and shape checked before its data is
    read: a header declaring a huge shape (a small file of deflated zeros) allocates nothing.

    Parameters
    ----------
    shape : tuple of int
        The shape the array must have (from the model header).
    kind : str
        The dtype kind it must have ("f" float, "u" unsigned integer).
    """
    member = f"{name}.npy"
    with zf.open(member) as fp:
        found_shape, dtype = _npy_header(fp, name, fail)
    if dtype.hasobject:
        raise fail("it contains pickled (object) arrays, which are never loaded")
    if dtype.kind != kind:
        raise fail(f"{name} has dtype {dtype}, expected {'float' if kind == 'f' else 'bytes'}")
    if found_shape != shape:
        raise fail(f"{name} has shape {found_shape}, expected {shape}")
    with zf.open(member) as fp:
        return np.lib.format.read_array(fp, allow_pickle=False)


def _read_archive(path: Path, fail: Callable[[str], Exception]) -> tuple[_Header, dict]:
    """The validated header and the arrays of a model file, each checked before it is read."""
    with zipfile.ZipFile(path) as zf:
        names = {n[: -len(".npy")] for n in zf.namelist() if n.endswith(".npy")}
        if "header_json" not in names:
            raise fail("no 'header_json' entry (a foreign .npz?)")
        missing = [a for a in ARRAYS if a not in names]
        if missing:
            raise fail(f"missing arrays {missing}")
        with zf.open("header_json.npy") as fp:
            shape, dtype = _npy_header(fp, "header_json", fail)
        if dtype.hasobject:
            raise fail("it contains pickled (object) arrays, which are never loaded")
        if dtype != np.uint8 or len(shape) != 1:
            raise fail("header_json is not a byte array")
        if shape[0] > MAX_HEADER_BYTES:
            raise fail(f"header_json has {shape[0]} bytes, at most {MAX_HEADER_BYTES} are read")
        header_raw = _read_member(zf, "header_json", shape, "u", fail)
        try:
            header = json.loads(header_raw.tobytes().decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise fail(f"header is not JSON ({exc})") from None
        parsed = _parse_header(header, fail)
        arrays = {a: _read_member(zf, a, parsed.shapes[a], "f", fail)
                  for a in ARRAYS + OPTIONAL_ARRAYS if a in names}
    return parsed, arrays


def load_model(path: str | Path):
    """Load and validate a model file; raises :class:`PIPFileError` naming the problem.

    Every ``.npy`` member's header is read first: its dtype and shape must be the ones the
    model header implies before any data is read (never unpickled).
    """
    path = Path(path)
    if not path.is_file():
        raise PIPFileError(f"model file not found: {path}")
    if not zipfile.is_zipfile(path):
        raise _fail(path, "not an .npz archive (no zip signature; truncated or another format?)")

    def fail(problem: str) -> PIPFileError:
        return _fail(path, problem)

    try:
        parsed, arrays = _read_archive(path, fail)
    except PIPFileError:
        raise
    except ValueError as exc:
        if "pickle" in str(exc).lower():
            raise fail("it contains pickled (object) arrays, which are never loaded") from None
        raise fail(f"cannot read it as .npz ({type(exc).__name__}: {exc})") from None
    except (zipfile.BadZipFile, zlib.error, NotImplementedError, OSError, EOFError,
            KeyError) as exc:
        raise fail(f"cannot read it as .npz ({type(exc).__name__}: {exc})") from None
    return _build_model(parsed, arrays, fail)


def _build_model(parsed: _Header, arrays: dict, fail: Callable[[str], Exception]):
    """The model from a validated header and its arrays, after every check of the arrays
    (presence, dtype, shape, finiteness, a positive definite covariance, ranges); raises
    ``fail(problem)``. Shared by loading and by :func:`save_model`, so that a file is never
    written that would not load."""
    from pip_model.primitive import PeriodicInteractionPrimitive

    config, basis = parsed.config, parsed.basis
    e, f = config.lookup_shape
    missing = [a for a in ARRAYS if a not in arrays]
    if missing:
        raise fail(f"missing arrays {missing}")
    fallback_found = [a for a in _lookup_shapes(FALLBACK_PREFIX, (e, f)) if a in arrays]
    if config.phase_fallback and len(fallback_found) < len(LOOKUP_FIELDS):
        raise fail(f"the config names a fallback phase pair {list(config.phase_fallback)} "
                   f"but the file has {len(fallback_found)} of its "
                   f"{len(LOOKUP_FIELDS)} lookup arrays")
    if fallback_found and not config.phase_fallback:
        raise fail("it has fallback lookup arrays but its config names no "
                   "[channels] phase_fallback")
    cadence_found = [a for a in CADENCE_ARRAYS if a in arrays]
    if cadence_found and len(cadence_found) < len(CADENCE_ARRAYS):
        raise fail(f"it has {cadence_found} of the cadence prior's arrays "
                   f"{list(CADENCE_ARRAYS)}: both or neither")
    unknown_found = [a for a in UNKNOWN_CADENCE_ARRAYS if a in arrays]
    if unknown_found and (len(unknown_found) < len(UNKNOWN_CADENCE_ARRAYS) or not cadence_found):
        raise fail(f"it has {unknown_found} of the unknown-cadence prior's arrays "
                   f"{list(UNKNOWN_CADENCE_ARRAYS)}: all or none, and only with the "
                   f"cadence prior's {list(CADENCE_ARRAYS)}")
    if cadence_found and not config.cadence_prior:
        raise fail("it has cadence prior arrays but its config has [model] "
                   "cadence_prior off")
    for name, shape in parsed.shapes.items():
        if name not in arrays:  # an optional array (checked present above otherwise)
            continue
        arr = arrays[name]
        if arr.dtype.kind != "f":
            raise fail(f"{name} has dtype {arr.dtype}, expected float")
        if arr.shape != shape:
            raise fail(f"{name} has shape {arr.shape}, expected {shape}")
        if not np.all(np.isfinite(arr)):
            raise fail(f"{name} contains NaN or Inf")
    _check_ranges(arrays, fail)
    cov = arrays["weight_cov"]
    if not _symmetric(cov):
        raise fail("weight_cov is not symmetric")
    try:
        np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        raise fail("weight_cov is not positive definite") from None
    cadence = None
    if cadence_found:
        ref, lo, hi = (float(v) for v in arrays["cadence_log_duration"])
        if not lo <= ref <= hi:
            raise fail(f"cadence_log_duration: expected lowest <= reference <= highest, "
                       f"got {[ref, lo, hi]}")
        cadence = CadencePrior(arrays["cadence_weight_slope"], ref, (lo, hi))
    unknown = None
    if unknown_found:
        p0 = arrays["unknown_cadence_cov"]
        if not _symmetric(p0):
            raise fail("unknown_cadence_cov is not symmetric")
        unknown = UnknownCadence(p0, arrays["unknown_cadence_cross"],
                                 float(arrays["unknown_cadence_var"][0]))
        try:
            unknown.observation()
        except PIPValueError as exc:
            raise fail(str(exc)) from None
    if np.any(arrays["noise_var"] <= 0):
        raise fail("noise variances must be positive")
    limits = arrays.get("observed_limits")
    if limits is not None and np.any(limits[0] > limits[1]):
        raise fail("observed_limits: a channel's lowest value exceeds its highest")
    for prefix in ("lookup", FALLBACK_PREFIX) if config.phase_fallback else ("lookup",):
        if np.any(arrays[f"{prefix}_upper"] <= arrays[f"{prefix}_lower"]) or np.any(
            arrays[f"{prefix}_scale"] <= 0
        ):
            raise fail(f"{prefix} grid bounds or scale are invalid")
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
    model.mean_cycle_duration_s_ = parsed.mean_duration_s
    model.sample_period_s_ = parsed.sample_period_s
    model.phase_rate_range_pct_per_s_ = arrays["phase_rate_range_pct_per_s"]
    model.observed_limits_ = limits
    model.header_ = parsed.raw
    return model


def _load_lookup(arrays: dict, prefix: str, grid: tuple[int, int]) -> PhaseLookupTable:
    """A lookup table from its validated arrays."""
    lookup = PhaseLookupTable(*grid)
    lookup.set_table(*(arrays[f"{prefix}_{f}"]
                       for f in ("lower", "upper", "scale", "table_pct", "distance", "spread_pct")))
    return lookup
