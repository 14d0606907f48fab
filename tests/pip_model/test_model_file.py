import json
import zipfile

import numpy as np
import pytest

from pip_model.errors import PIPFileError
from pip_model.primitive import PeriodicInteractionPrimitive


def test_save_load_round_trip_is_exact(small_model, tmp_path, small_test_recording):
    path = small_model.save(tmp_path / "m.npz")
    loaded = PeriodicInteractionPrimitive.load(path)
    assert loaded.channel_names == small_model.channel_names
    assert loaded.config == small_model.config
    for attr in ("weight_mean_", "weight_cov_", "noise_var_", "phase_rate_range_pct_per_s_"):
        assert np.array_equal(getattr(loaded, attr), getattr(small_model, attr))
    assert np.array_equal(loaded.lookup_.table_pct_, small_model.lookup_.table_pct_)
    assert np.array_equal(loaded.lookup_.spread_pct_, small_model.lookup_.spread_pct_)
    assert loaded.sample_period_s_ == small_model.sample_period_s_
    x = small_test_recording.select(small_model.observed_names)[:300]
    a = small_model.start_estimator(sample_period_s=0.01)
    b = loaded.start_estimator(sample_period_s=0.01)
    for row in x:
        ra, rb = a.step(row), b.step(row)
        assert np.array_equal(ra.mean, rb.mean) and ra.phase_pct == rb.phase_pct


def _rewrite(src, dst, mutate):
    with np.load(src, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    mutate(arrays)
    np.savez(dst, **arrays)
    return dst


@pytest.mark.parametrize(
    "mutate,match",
    [
        (lambda a: a.pop("weight_cov"), "missing arrays"),
        (lambda a: a.pop("header_json"), "no 'header_json'"),
        (lambda a: a.__setitem__("weight_mean", a["weight_mean"][:-1]), "weight_mean has shape"),
        (lambda a: a["noise_var"].__setitem__(0, np.nan), "noise_var contains NaN"),
        (lambda a: a.__setitem__("weight_cov", -a["weight_cov"]), "not positive definite"),
        (
            lambda a: a.__setitem__(
                "header_json", np.frombuffer(b'{"format": "other"}', dtype=np.uint8)
            ),
            "header format is 'other'",
        ),
        (
            lambda a: a.__setitem__("header_json", np.frombuffer(b"{not json", dtype=np.uint8)),
            "header is not JSON",
        ),
    ],
)
def test_corrupt_or_foreign_files_fail_cleanly(small_model, tmp_path, mutate, match):
    good = small_model.save(tmp_path / "good.npz")
    bad = _rewrite(good, tmp_path / "bad.npz", mutate)
    with pytest.raises(PIPFileError, match=match):
        PeriodicInteractionPrimitive.load(bad)


def test_wrong_version_truncated_and_non_npz_files(small_model, tmp_path):
    good = small_model.save(tmp_path / "good.npz")

    def bump(a):
        header = json.loads(a["header_json"].tobytes())
        header["version"] = 99
        a["header_json"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)

    with pytest.raises(PIPFileError, match="format version 99"):
        PeriodicInteractionPrimitive.load(_rewrite(good, tmp_path / "v.npz", bump))
    data = good.read_bytes()
    truncated = tmp_path / "trunc.npz"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(PIPFileError, match="not an .npz archive|cannot read it as .npz"):
        PeriodicInteractionPrimitive.load(truncated)
    text = tmp_path / "text.npz"
    text.write_text("hello")
    with pytest.raises(PIPFileError, match="not an .npz archive"):
        PeriodicInteractionPrimitive.load(text)
    with pytest.raises(PIPFileError, match="model file not found"):
        PeriodicInteractionPrimitive.load(tmp_path / "missing.npz")


def test_pickled_object_arrays_are_refused(small_model, tmp_path):
    good = small_model.save(tmp_path / "good.npz")

    def add_object(a):
        a["weight_mean"] = np.array([object()], dtype=object)

    bad = tmp_path / "obj.npz"
    with np.load(good, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    add_object(arrays)
    np.savez(bad, **arrays)  # writes a pickle inside the archive
    assert zipfile.is_zipfile(bad)
    with pytest.raises(PIPFileError, match="pickled .object. arrays, which are never loaded"):
        PeriodicInteractionPrimitive.load(bad)


@pytest.fixture(scope="module")
def fallback_model(small_config):
    from dataclasses import replace

    from pip_model.synthetic import synthetic_recording

    cfg = replace(small_config, phase_fallback=("obs0", "obs1"))
    recs = [synthetic_recording(s, n_observed_extra=2, n_latent=2) for s in range(3)]
    return PeriodicInteractionPrimitive(cfg).fit(recs)


def test_the_fallback_phase_lookup_round_trips(fallback_model, small_model, tmp_path):
    assert small_model.fallback_lookup_ is None
    table = fallback_model.fallback_lookup_
    assert table.table_pct_.shape == fallback_model.config.lookup_shape
    assert not np.array_equal(table.table_pct_, fallback_model.lookup_.table_pct_)
    loaded = PeriodicInteractionPrimitive.load(fallback_model.save(tmp_path / "fb.npz"))
    assert loaded.config.phase_fallback == ("obs0", "obs1")
    for attr in ("table_pct_", "distance_", "spread_pct_", "lower_", "upper_", "scale_"):
        assert np.array_equal(getattr(loaded.fallback_lookup_, attr), getattr(table, attr))
    assert PeriodicInteractionPrimitive.load(small_model.save(tmp_path / "no.npz")) \
        .fallback_lookup_ is None


def _set_fallback_in_header(names):
    def mutate(a):
        header = json.loads(a["header_json"].tobytes())
        header["config"]["channels"]["phase_fallback"] = names
        a["header_json"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    return mutate


@pytest.mark.parametrize("which,mutate,match", [
    ("fallback", lambda a: a.pop("fallback_lookup_scale"), "has 5 of its 6 lookup arrays"),
    ("fallback", lambda a: a.__setitem__("fallback_lookup_table_pct",
                                         a["fallback_lookup_table_pct"][:-1]),
     "fallback_lookup_table_pct has shape"),
    ("fallback", lambda a: a["fallback_lookup_scale"].__setitem__(0, -1.0),
     "fallback_lookup grid bounds or scale are invalid"),
    ("fallback", _set_fallback_in_header([]), "has fallback lookup arrays but its config names"),
    ("plain", _set_fallback_in_header(["obs0", "obs1"]), "has 0 of its 6 lookup arrays"),
])
def test_a_fallback_lookup_that_does_not_match_its_config_fails_cleanly(
        fallback_model, small_model, tmp_path, which, mutate, match):
    good = (fallback_model if which == "fallback" else small_model).save(tmp_path / "good.npz")
    bad = _rewrite(good, tmp_path / "bad.npz", mutate)
    with pytest.raises(PIPFileError, match=match):
        PeriodicInteractionPrimitive.load(bad)
