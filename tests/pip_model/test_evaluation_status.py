"""The evaluation's status shares: each estimator bit's share of the scored samples."""

import numpy as np

from pip_model.evaluation import StreamResult, score
from pip_model.online import Status


def _result(status: list[int]) -> StreamResult:
    n = len(status)
    ones = np.ones((n, 1))
    return StreamResult(np.zeros(n), ones, ones, np.ones(n, dtype=np.int64), ones, None,
                        np.array(status, dtype=np.int64))


def test_status_shares_count_each_bit_over_the_scored_samples():
    gated_missing = int(Status.GATED | Status.MISSING_INPUT)
    a = _result([int(Status.ACQUIRING)] * 10 + [0, gated_missing, int(Status.MISSING_INPUT), 0])
    b = _result([int(Status.ACQUIRING)] * 10 + [int(Status.CADENCE_RESET), 0, 0, 0])
    # The first 10 samples (1 s at 10 Hz) are warm-up: the ACQUIRING samples are not scored.
    out = score([a, b], ("ch",), warmup_s=1.0, sample_rate_hz=10.0)["status_share"]
    assert out["ACQUIRING"] == 0.0
    assert out["MISSING_INPUT"] == 2 / 8 and out["GATED"] == 1 / 8
    assert out["CADENCE_RESET"] == 1 / 8 and out["PHASE_FALLBACK"] == 0.0
    assert set(out) == {f.name for f in Status if int(f)}


def test_no_status_shares_without_status_bits():
    plain = StreamResult(np.zeros(3), np.ones((3, 1)), np.ones((3, 1)),
                         np.ones(3, dtype=np.int64), np.ones((3, 1)), None)
    assert "status_share" not in score([plain], ("ch",))
