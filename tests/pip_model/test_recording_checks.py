"""Recordings: event values checked before the int8 cast, a byte-order mark, too few samples
and non-UTF-8 files named; the sample period of a fit from the recordings it learns from."""

from dataclasses import replace

import numpy as np
import pytest

from pip_model.errors import PIPFileError, PIPValueError
from pip_model.io import Recording, read_recording
from pip_model.primitive import PeriodicInteractionPrimitive
from pip_model.synthetic import synthetic_recording

HEADER = "time_s,a_deg,gait_event\n"


@pytest.mark.parametrize("value", ["257", "0.5", "2", "-1", "inf"])
def test_event_values_other_than_0_and_1_are_refused(tmp_path, value):
    """257 used to wrap to a heel strike (int8), 0.5 to none."""
    path = tmp_path / "r.csv"
    path.write_text(f"{HEADER}0.00,1.0,1\n0.01,2.0,{value}\n0.02,3.0,0\n")
    with pytest.raises(PIPFileError, match=r"r.csv: data row 2: gait_event must be 0 or 1"):
        read_recording(path)


def test_a_recording_checks_its_event_values_before_the_int8_cast():
    rec = Recording(np.arange(3) * 0.01, np.zeros((3, 1)), ("a",), np.array([1, 0, 1]))
    assert rec.gait_event.dtype == np.int8 and rec.gait_event.tolist() == [1, 0, 1]
    with pytest.raises(PIPValueError,
                       match="gait_event: expected 0 or 1 in x.csv, got 257 at sample 1"):
        Recording(np.arange(3) * 0.01, np.zeros((3, 1)), ("a",), np.array([1, 257, 0]),
                  source="x.csv")


def test_a_byte_order_mark_is_skipped(tmp_path):
    path = tmp_path / "bom.csv"
    path.write_bytes(("\ufeff" + HEADER + "0.00,1.0,1\n0.01,2.0,\n").encode("utf-8"))
    rec = read_recording(path)
    assert rec.channel_names == ("a_deg",) and rec.gait_event.tolist() == [1, 0]


def test_a_single_row_is_refused_naming_the_file(tmp_path):
    path = tmp_path / "one.csv"
    path.write_text(f"{HEADER}0.00,1.0,1\n")
    with pytest.raises(PIPFileError, match=r"one.csv: one data row; a recording needs at least 2"):
        read_recording(path)


@pytest.mark.parametrize("suffix,head", [
    (".csv", b""), (".mot", b"name walk\nendheader\n"), (".sto", b"endheader\n")])
def test_a_file_that_is_not_utf8_is_named(tmp_path, suffix, head):
    path = tmp_path / f"latin1{suffix}"
    path.write_bytes(head + "time\tangle_\xb0\n0.0\t1.0\n0.01\t2.0\n".encode("latin-1"))
    with pytest.raises(PIPFileError, match=rf"latin1\{suffix}: not a UTF-8 text"):
        read_recording(path)


def _recs(**kw):
    return [synthetic_recording(s, n_observed_extra=2, n_latent=2, **kw) for s in range(3)]


def test_a_recording_whose_cycles_are_all_rejected_does_not_set_the_sample_period(small_config):
    """A recording with its time in ms: every cycle is "too long" and rejected, but the median
    over every recording's periods used to make it the model's update period."""
    base = PeriodicInteractionPrimitive(small_config).fit(_recs())
    ms = synthetic_recording(7, n_observed_extra=2, n_latent=2)
    ms = replace(ms, time_s=ms.time_s * 1000.0, source="ms.csv")
    with_ms = PeriodicInteractionPrimitive(small_config).fit(_recs() + [ms, ms, ms, ms])
    assert with_ms.report_.n_cycles_used == base.report_.n_cycles_used
    assert with_ms.sample_period_s_ == base.sample_period_s_
    assert base.sample_period_s_ == pytest.approx(0.01)
    all_periods = np.concatenate([np.diff(r.time_s) for r in _recs()])
    assert base.sample_period_s_ == float(np.median(all_periods))  # as before for one rate


def test_recordings_at_different_rates_are_refused_naming_them(small_config):
    slow = replace(synthetic_recording(5, n_observed_extra=2, n_latent=2, sample_rate_hz=50.0),
                   source="slow.csv")
    with pytest.raises(PIPValueError, match=r"different sample rates \(.*100 Hz, .*"
                                            r"slow.csv 50 Hz\)"):
        PeriodicInteractionPrimitive(small_config).fit(_recs() + [slow])
