"""The controller's one-pass input screen: frozen, implausible and non-finite values."""

from __future__ import annotations

import numpy as np

from pip_model import frozen_inputs
from pip_model.input_screen import FROZEN, MISSING, screen


def _bounds(n, low=-100.0, high=100.0):
    return np.vstack([np.full(n, low), np.full(n, high)])


def test_non_finite_and_implausible_values_become_nan_and_the_rest_pass():
    x = np.array([1.0, np.nan, np.inf, -np.inf, 150.0, -100.0])
    out = np.empty_like(x)
    flags = screen(x, np.zeros((4, x.size)), 0, _bounds(x.size), out)
    assert flags == MISSING
    np.testing.assert_array_equal(np.isnan(out), [False, True, True, True, True, False])
    assert out[0] == 1.0 and out[5] == -100.0
    assert x[4] == 150.0  # the input is not modified
    flags = screen(np.array([1.0, 2.0]), np.zeros((4, 2)), 0, _bounds(2, -np.inf, np.inf),
                   out[:2])
    assert flags == 0 and list(out[:2]) == [1.0, 2.0]


def test_the_frozen_rule_is_the_frozen_input_check_s():
    rng = np.random.default_rng(0)
    n, limit = 3, 4
    lo, hi = np.full(n, -5.0), np.full(n, 5.0)
    a, b = frozen_inputs.new_state(lo, hi), frozen_inputs.new_state(lo, hi)
    out_a, out_b = np.empty(n), np.empty(n)
    frozen_any = False
    for k in range(60):
        x = rng.normal(size=n)
        if 10 <= k < 30:
            x[1] = 0.5  # stuck inside the training range: frozen after `limit` repeats
        if 35 <= k < 50:
            x[2] = 5.0  # stuck at the clip level: never frozen
        frozen = frozen_inputs.mark_frozen(x, a, limit, out_a)
        flags = screen(x, b, limit, _bounds(n), out_b)
        np.testing.assert_array_equal(out_a, out_b)
        np.testing.assert_array_equal(a, b)
        assert bool(flags & FROZEN) == frozen
        assert bool(flags & MISSING) == bool(np.isnan(out_b).any())
        frozen_any |= frozen
    assert frozen_any
