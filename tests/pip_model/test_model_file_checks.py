"""Model files are checked before their data is read (declared shapes, strict header types,
finite header scalars), and a model the loader would refuse is never written."""

import json
import struct
import tracemalloc
import zipfile
from dataclasses import replace

import numpy as np
import pytest

from pip_model.errors import PIPFileError, PIPValueError
from pip_model.primitive import PeriodicInteractionPrimitive
from pip_model.synthetic import synthetic_recording


def _npy_header(shape, descr="<f8"):
    """An .npy version 1.0 header declaring ``shape``."""
    d = f"{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape!r}, }}"
    d += " " * ((64 - (10 + len(d) + 1) % 64) % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(d)) + d.encode()


def _replace_member(src, dst, name, write):
    """Copy the archive ``src`` to ``dst`` with member ``name`` written by ``write(fh)``."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename != name:
                zout.writestr(item.filename, zin.read(item.filename))
                continue
            with zout.open(name, "w", force_zip64=True) as fh:
                write(fh)
    return dst


def _peak_bytes_of_load(path):
    tracemalloc.start()
    try:
        with pytest.raises(PIPFileError) as info:
            PeriodicInteractionPrimitive.load(path)
        return tracemalloc.get_traced_memory()[1], str(info.value)
    finally:
        tracemalloc.stop()


def test_a_huge_declared_shape_is_refused_without_allocating_it(small_model, tmp_path):
    """A 64-byte weight_cov.npy declaring 5000 x 5000 float64 (200 MB): the loader used to
    allocate the declared array before finding the data missing."""
    good = small_model.save(tmp_path / "good.npz")
    bad = _replace_member(good, tmp_path / "huge.npz", "weight_cov.npy",
                          lambda fh: fh.write(_npy_header((5000, 5000)) + b"\0" * 64))
    assert bad.stat().st_size < 200_000
    peak, message = _peak_bytes_of_load(bad)
    n_w = small_model.n_channels * small_model.config.n_basis
    assert message == (f"{bad}: not a valid PIP model file: weight_cov has shape (5000, 5000), "
                       f"expected ({n_w}, {n_w})")
    assert peak < 8 * 2**20, f"the loader allocated {peak / 2**20:.0f} MB"


def test_a_zip_bomb_member_is_refused_before_its_data_is_read(small_model, tmp_path):
    """Deflated zeros that inflate to a valid 2000 x 2000 array (32 MB) in a small file."""
    good = small_model.save(tmp_path / "good.npz")

    def zeros(fh):
        fh.write(_npy_header((2000, 2000)))
        chunk = b"\0" * 8000
        for _ in range(2000 * 2000 * 8 // len(chunk)):
            fh.write(chunk)

    bad = _replace_member(good, tmp_path / "bomb.npz", "weight_cov.npy", zeros)
    assert bad.stat().st_size < 2**20
    peak, message = _peak_bytes_of_load(bad)
    assert "weight_cov has shape (2000, 2000)" in message
    assert peak < 8 * 2**20, f"the loader allocated {peak / 2**20:.0f} MB"


def test_an_object_dtype_is_refused_from_the_npy_header(small_model, tmp_path):
    good = small_model.save(tmp_path / "good.npz")
    bad = _replace_member(good, tmp_path / "obj.npz", "noise_var.npy",
                          lambda fh: fh.write(_npy_header((1000000,), "|O") + b"\0" * 64))
    with pytest.raises(PIPFileError, match=r"pickled \(object\) arrays, which are never loaded"):
        PeriodicInteractionPrimitive.load(bad)


def _with_header(src, dst, change):
    with np.load(src, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    header = json.loads(arrays["header_json"].tobytes())
    change(header)
    arrays["header_json"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez(dst, **arrays)
    return dst


def _set(*keys_and_value):
    *keys, value = keys_and_value

    def change(header):
        target = header
        for k in keys[:-1]:
            target = target[k]
        target[keys[-1]] = value
    return change


@pytest.mark.parametrize("change,match", [
    # non-finite or out-of-range scalars (evaluate then raised OverflowError)
    (_set("mean_cycle_duration_s", float("nan")), "mean_cycle_duration_s: expected a finite"),
    (_set("mean_cycle_duration_s", float("inf")), "mean_cycle_duration_s: expected a finite"),
    (_set("mean_cycle_duration_s", -1.0), "mean_cycle_duration_s: expected a finite"),
    (_set("mean_cycle_duration_s", "1.0"), "mean_cycle_duration_s: expected a finite"),
    (_set("sample_period_s", float("inf")), "sample_period_s: expected a finite"),
    (_set("sample_period_s", 0.0), "sample_period_s: expected a finite"),
    # strict types (n_basis "abc" gave "invalid literal for int()", 15.7 was truncated)
    (_set("basis", "n_basis", "abc"), "basis.n_basis: expected an integer"),
    (_set("basis", "n_basis", 10.7), "basis.n_basis: expected an integer"),
    (_set("basis", "n_basis", True), "basis.n_basis: expected an integer"),
    (_set("basis", "n_basis", 11), "basis.n_basis: expected the config's n_basis 10"),
    (_set("basis", "kappa", "a"), "basis.kappa: expected a finite value > 0"),
    (_set("basis", "kappa", float("nan")), "basis.kappa: expected a finite value > 0"),
    (_set("basis", "abc"), r"basis: expected a table"),
    (_set("config", [1, 2]), r"config: expected a table"),
    (_set("config", "model", "abc"), r"\[model\]: expected a table"),
    (_set("config", "model", "n_basis", 100000), "n_basis: expected an integer in"),
    (_set("version", True), "format version True"),
    (_set("version", 1.0), "format version 1.0"),
    (_set("version", "1"), "format version '1'"),
])
def test_bad_header_values_are_refused_in_one_line(small_model, tmp_path, change, match):
    good = small_model.save(tmp_path / "good.npz")
    bad = _with_header(good, tmp_path / "bad.npz", change)
    with pytest.raises(PIPFileError, match=match) as info:
        PeriodicInteractionPrimitive.load(bad)
    assert str(info.value).startswith(f"{bad}: not a valid PIP model file: ")
    assert "\n" not in str(info.value)


def _recordings(cell_value=None):
    recs = [synthetic_recording(s, n_observed_extra=2, n_latent=2) for s in range(3)]
    if cell_value is not None:
        data = recs[1].data.copy()
        data[500, recs[1].index("obs0")] = cell_value
        recs[1] = replace(recs[1], data=data)
    return recs


def test_an_inf_cell_is_missing_data_as_nan_is(small_config, tmp_path):
    with_nan = PeriodicInteractionPrimitive(small_config).fit(_recordings(np.nan))
    with_inf = PeriodicInteractionPrimitive(small_config).fit(_recordings(np.inf))
    for attr in ("weight_mean_", "weight_cov_", "noise_var_", "observed_limits_"):
        np.testing.assert_array_equal(getattr(with_inf, attr), getattr(with_nan, attr))
    np.testing.assert_array_equal(with_inf.lookup_.table_pct_, with_nan.lookup_.table_pct_)
    loaded = PeriodicInteractionPrimitive.load(with_inf.save(tmp_path / "inf.npz"))
    np.testing.assert_array_equal(loaded.noise_var_, with_nan.noise_var_)


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning",
                            "ignore:invalid value:RuntimeWarning")
def test_a_model_the_loader_would_refuse_is_not_written(small_config, tmp_path):
    """1e300 in one cell is finite, but overflows the fit: the model was written and then
    refused by the loader ("noise_var contains NaN or Inf")."""
    model = PeriodicInteractionPrimitive(small_config).fit(_recordings(1e300))
    path = tmp_path / "m.npz"
    with pytest.raises(PIPValueError, match=r"is not written: .*NaN or Inf; the fit of "
                                            r"\['obs0'\] is not finite: extreme values"):
        model.save(path)
    assert not path.exists() and not list(tmp_path.iterdir())


@pytest.mark.parametrize(("array", "edit", "match"), [
    ("lookup_table_pct", lambda a: a + 150.0, r"lookup_table_pct: expected phases in \[0, 100\]"),
    ("lookup_distance", lambda a: a - 1e3, "lookup_distance: expected values >= 0"),
    ("lookup_spread_pct", lambda a: -np.abs(a) - 1.0, "lookup_spread_pct: expected values >= 0"),
    ("noise_var", lambda a: a * 0.0, "noise_var: expected values > 0"),
    ("phase_rate_range_pct_per_s", lambda a: a[::-1] * np.array([1.0, -1.0]),
     "phase_rate_range_pct_per_s: expected 0 < lowest <= highest"),
])
def test_arrays_no_fit_can_give_are_refused(small_model, tmp_path, array, edit, match):
    good = small_model.save(tmp_path / "good.npz")
    with np.load(good) as npz:
        value = edit(npz[array].astype(float))
    bad = _replace_member(good, tmp_path / "bad.npz", f"{array}.npy",
                          lambda fh: np.lib.format.write_array(fh, value))
    with pytest.raises(PIPFileError, match=match):
        PeriodicInteractionPrimitive.load(bad)
    PeriodicInteractionPrimitive.load(good)  # the file it came from loads
