import numpy as np
import pytest

from pip_model.basis import VonMisesBasis
from pip_model.errors import PIPValueError


@pytest.mark.parametrize("n_basis,kappa", [(10, None), (15, 40.0), (12, 800.0)])
def test_analytic_derivative_matches_finite_difference(n_basis, kappa):
    basis = VonMisesBasis(n_basis, kappa)
    phase = np.linspace(0.0, 100.0, 257)
    h = 1e-5
    fd = (basis.values(phase + h) - basis.values(phase - h)) / (2 * h)
    scale = np.abs(basis.derivative(phase)).max()
    assert np.allclose(basis.derivative(phase), fd, atol=1e-7 * scale, rtol=1e-6)


def test_periodic_values_and_derivatives():
    basis = VonMisesBasis(12)
    assert np.allclose(basis.values(0.0), basis.values(100.0), atol=1e-14)
    assert np.allclose(basis.derivative(0.0), basis.derivative(100.0), atol=1e-14)
    assert np.allclose(basis.values(-37.5), basis.values(62.5), atol=1e-14)


def test_normalisation_integrates_to_one_over_the_circle():
    basis = VonMisesBasis(10, 5.0)
    phase = np.linspace(0.0, 100.0, 20001)[:-1]
    # integral over alpha*phi in [0, 2 pi) of a von Mises density is 1
    integral = basis.values(phase).mean(axis=0) * 2 * np.pi
    assert np.allclose(integral, 1.0, rtol=1e-9)


def test_large_kappa_is_finite():
    basis = VonMisesBasis(15, 5000.0)
    v = basis.values(np.linspace(0, 100, 11))
    assert np.all(np.isfinite(v)) and v.max() > 0


def test_scalar_fast_path_equals_vector():
    basis = VonMisesBasis(12)
    out = np.empty(12)
    assert np.allclose(basis.scalar_values(42.3, out), basis.values(42.3))


@pytest.mark.parametrize(
    "kwargs,match", [({"n_basis": 1}, "n_basis"), ({"n_basis": 5, "kappa": -1}, "kappa")]
)
def test_bad_parameters(kwargs, match):
    with pytest.raises(PIPValueError, match=match):
        VonMisesBasis(**kwargs)
