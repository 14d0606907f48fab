"""Who walked which recording, when nobody said: groups of similar recordings.

The leave-one-person-out choice of the command's cross-shrinkage (``control_cross_shrinkage =
"cv1se"`` or ``"cv"``) must hold out all of a person's recordings together: a person's other
recordings left in the training folds leak that person's relation between sensors and command
into the score, and the rule then shrinks too little ("cv" chooses 0 on the demo's files, each
counted as a person). The two possible errors of a grouping are not alike:

- a person split over two groups leaks, as above;
- two persons in one group only make one fold hold out more data, which costs a little
  precision and nothing else.

So, when the persons are unknown, recordings are grouped conservatively: the connected
components of the graph that links each recording to its two nearest neighbours, by their mean
cycle (basis weights of the observed channels) after the population's trend with cycle duration
(walking speed) is regressed out. Insole gains, sensor placement and a person's own curve shapes
make a person's recordings each other's nearest neighbours across speeds; on the walker's 22
persons x 5 speeds no person was ever split and the components were nearly the persons
(``benchmarks/measure_filter_choices.py`` scores the shrinkage it leads to). When every person
has a single recording, every recording's neighbours are other people's and the graph connects;
:func:`infer_persons` then keeps one person per recording, which is right for such data.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from pip_model.errors import PIPValueError

N_NEIGHBOURS = 2
"""Each recording is linked to this many nearest neighbours (1 splits a person's speeds into
pairs; 2 kept every person whole on the walker)."""


def speed_adjusted_features(features: np.ndarray, durations_s: np.ndarray) -> np.ndarray:
    """Recording features minus their population trend with cycle duration, standardised.

    Parameters
    ----------
    features : ndarray, shape (n_recordings, n_features)
        A recording's mean cycle (e.g. mean basis weights of its observed channels).
    durations_s : ndarray, shape (n_recordings,)
        The recording's mean cycle duration, a proxy for its walking speed.

    Returns
    -------
    ndarray, shape (n_recordings, n_features)
        Residuals of a quadratic fit in duration, each feature scaled to unit SD (features with
        no spread left are zero).
    """
    x = np.asarray(features, dtype=float)
    d = np.asarray(durations_s, dtype=float)
    if x.ndim != 2 or d.shape != (x.shape[0],):
        raise PIPValueError(
            f"features (n, f) and durations_s (n,) expected, got {x.shape} and {d.shape}"
        )
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(d))):
        raise PIPValueError("features and durations_s must be finite")
    n = x.shape[0]
    # A quadratic trend needs more recordings than coefficients to leave anything.
    n_terms = min(3, max(n - 1, 1))
    centred = d - d.mean()
    span = np.ptp(d)
    design = np.vander(centred / span if span > 0 else centred, n_terms, increasing=True)
    coef, *_ = np.linalg.lstsq(design, x, rcond=None)
    resid = x - design @ coef
    sd = resid.std(axis=0)
    # Rounding noise of a feature that the trend explains must not be blown up to unit SD.
    keep = sd > 1e-9 * (1.0 + np.abs(x).max(axis=0))
    out = np.zeros_like(resid)
    out[:, keep] = resid[:, keep] / sd[keep]
    return out


def infer_persons(features: np.ndarray, durations_s: np.ndarray) -> np.ndarray:
    """Group recordings that are likely one person's (see the module docstring).

    Parameters
    ----------
    features : ndarray, shape (n_recordings, n_features)
        Each recording's mean cycle (mean basis weights of its observed channels).
    durations_s : ndarray, shape (n_recordings,)
        Each recording's mean cycle duration.

    Returns
    -------
    ndarray of int, shape (n_recordings,)
        Group index of each recording, ``0 .. n_groups - 1``, numbered by first appearance.
        Each recording is its own group when there are fewer than ``N_NEIGHBOURS + 2``
        recordings (no neighbourhood to judge by), and when the graph is connected: one group
        would leave no fold to hold out, and one recording per person (every recording's
        neighbours are other people's) connects it.
    """
    z = speed_adjusted_features(features, durations_s)
    n = z.shape[0]
    if n < N_NEIGHBOURS + 2:
        return np.arange(n)
    sq = np.sum(z * z, axis=1)
    dist2 = sq[:, None] + sq[None, :] - 2.0 * (z @ z.T)
    np.fill_diagonal(dist2, np.inf)
    # Ties broken by index (stable sort), so the result does not depend on float noise alone.
    nearest = np.argsort(dist2, axis=1, kind="stable")[:, :N_NEIGHBOURS]
    rows = np.repeat(np.arange(n), N_NEIGHBOURS)
    graph = coo_matrix((np.ones(rows.size), (rows, nearest.ravel())), shape=(n, n))
    n_groups, labels = connected_components(graph, directed=False)
    if n_groups < 2:
        return np.arange(n)
    # Number groups by first appearance (connected_components' numbering is already so, but
    # that is not documented).
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    order = np.argsort(np.argsort(first))
    return order[inverse]
