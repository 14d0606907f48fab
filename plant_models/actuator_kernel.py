"""Compiled inner loop of the ankle actuator (numba, compiled once per machine and cached).

:meth:`plant_models.actuator.AnkleActuator.step` advances the drive and the plant by ``m``
internal ticks per call (5 in a 1 ms step at the default 0.2 ms). As a Python loop that step
cost 67-84 us on the project's 2-core host; with the loop compiled, 31 us, most of it now the
CAN link and the result dict (5,000 steps of a sine command, both timed in one process).
The arithmetic is the Python version's, term by term and in the same order, and
numba without ``fastmath`` keeps IEEE semantics (no fused multiply-adds, no reassociation), so
the results are bit-identical to it: on 3 link settings x 6,000 steps (NaN and out-of-range
commands, NaN loads, 1 and 2 ms steps) every output and the final state equalled those of the
Python loop it replaced, and ``tests/plant_models/test_actuator_kernel.py`` checks the compiled
loop against the same function interpreted (``advance.py_func``).

The CAN link stays in Python: the caller takes the command frames due within the step off the
link first and passes their ticks and values (:func:`due_frames`).

Array conventions (float64, C-contiguous, modified in place):

- ``x`` (5,): current (A), gearbox output angle and speed (rad, rad/s), joint angle and speed;
- ``ctrl`` (8,): command (rad), filtered motor speed, last motor-angle measurement, filtered
  deflection, position and current integrators, speed feedforward, tick of the last command
  frame (-1 = none);
- ``aux`` (4,): last voltage (V), last current request (A), winding and housing temperature (C);
- ``energy`` (7,): the cumulative energies of ``actuator._ENERGY_KEYS`` (J);
- ``params`` (:data:`N_PARAMS`,): ``Ad`` (25, row-major), ``Bd`` (15), then :data:`SCALARS`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

SCALARS: tuple[str, ...] = (
    "h", "R", "br", "bj", "tc", "gb", "weps", "k", "ktn", "qm", "qj", "rng", "kst", "bst",
    "vbus", "tpk", "wmax", "kpi", "kii", "kpp", "kip", "kv", "av", "ad", "gff", "tamb", "rwh",
    "rha", "cth", "chs", "td", "tmax", "ipk", "icont", "kff",
)
"""Names of the scalar parameters, in their order after ``Ad`` and ``Bd`` in ``params``."""
N_PARAMS = 25 + 15 + len(SCALARS)


def pack_params(ad: tuple, bd: tuple, scalars: dict) -> np.ndarray:
    """The ``params`` array of :func:`advance`.

    Parameters
    ----------
    ad : sequence of float, length 25
        Discrete plant matrix ``Ad`` (5 x 5), row-major.
    bd : sequence of float, length 15
        Input matrix ``Bd`` (5 x 3), row-major.
    scalars : dict
        Every name of :data:`SCALARS`.

    Returns
    -------
    ndarray, shape (N_PARAMS,)
    """
    if len(ad) != 25 or len(bd) != 15:
        raise ValueError(f"expected 25 Ad and 15 Bd entries, got {len(ad)} and {len(bd)}")
    return np.array([*ad, *bd, *(float(scalars[name]) for name in SCALARS)], dtype=float)


def due_frames(queue, first_tick: int, n_ticks: int, ticks_out: np.ndarray,
               values_out: np.ndarray) -> int:
    """Take the command frames due in ticks ``first_tick .. first_tick + n_ticks - 1`` off a queue.

    A frame is delivered at ``max(arrival, first_tick)``; of several delivered at the same
    tick the newest counts (as :meth:`CanLink.receive` returns it).

    Parameters
    ----------
    queue : collections.deque of (int, tuple)
        The link's ``cmd`` queue, arrival ticks non-decreasing; the due frames are removed.
    first_tick, n_ticks : int
    ticks_out : ndarray of int64, shape (>= len(queue),)
        Output: strictly increasing delivery ticks in its first ``f`` entries.
    values_out : ndarray, shape (>= len(queue),)
        Output: the command (rad) delivered at each.

    Returns
    -------
    int
        ``f``, the number of deliveries.
    """
    last = first_tick + n_ticks - 1
    f = 0
    while queue and queue[0][0] <= last:
        arrival, payload = queue.popleft()
        tick = arrival if arrival > first_tick else first_tick
        if f and ticks_out[f - 1] == tick:
            values_out[f - 1] = payload[0]
        else:
            ticks_out[f] = tick
            values_out[f] = payload[0]
            f += 1
    return f


@njit(cache=True)
def advance(x, ctrl, aux, energy, params, load, n0, m, frame_ticks, frame_values, nf):
    """Advance drive and plant by ``m`` internal ticks from tick ``n0`` (state in place).

    Parameters
    ----------
    x, ctrl, aux, energy, params : ndarray
        See the module docstring.
    load : float
        External torque on the joint (N.m), finite, held over the ticks.
    n0, m : int
        First tick and number of ticks.
    frame_ticks : ndarray of int64, shape (>= nf,)
        Ticks at which a command frame is delivered (from :func:`due_frames`).
    frame_values : ndarray, shape (>= nf,)
        Their commands (rad); NaN = hold the last valid command (and stop the feedforward).
    nf : int
        Number of deliveries.
    """
    (a00, a01, a02, a03, a04, a10, a11, a12, a13, a14, a20, a21, a22, a23, a24,
     a30, a31, a32, a33, a34, a40, a41, a42, a43, a44) = (
        params[0], params[1], params[2], params[3], params[4], params[5], params[6],
        params[7], params[8], params[9], params[10], params[11], params[12], params[13],
        params[14], params[15], params[16], params[17], params[18], params[19], params[20],
        params[21], params[22], params[23], params[24])  # fmt: skip
    (b00, b01, b02, b10, b11, b12, b20, b21, b22, b30, b31, b32, b40, b41, b42) = (
        params[25], params[26], params[27], params[28], params[29], params[30], params[31],
        params[32], params[33], params[34], params[35], params[36], params[37], params[38],
        params[39])  # fmt: skip
    s0 = 40
    h = params[s0]
    R, br, bj, tc, gb, weps = (params[s0 + 1], params[s0 + 2], params[s0 + 3],
                               params[s0 + 4], params[s0 + 5], params[s0 + 6])
    k, ktn, qm, qj, rng = (params[s0 + 7], params[s0 + 8], params[s0 + 9], params[s0 + 10],
                           params[s0 + 11])
    kst, bst, vbus, tpk, wmax = (params[s0 + 12], params[s0 + 13], params[s0 + 14],
                                 params[s0 + 15], params[s0 + 16])
    kpi, kii, kpp, kip, kv, av, ad, gff = (params[s0 + 17], params[s0 + 18], params[s0 + 19],
                                           params[s0 + 20], params[s0 + 21], params[s0 + 22],
                                           params[s0 + 23], params[s0 + 24])
    tamb, rwh, rha, cth, chs, td, tmax, ipk, icont = (
        params[s0 + 25], params[s0 + 26], params[s0 + 27], params[s0 + 28], params[s0 + 29],
        params[s0 + 30], params[s0 + 31], params[s0 + 32], params[s0 + 33])  # fmt: skip
    kff = params[s0 + 34]
    inv_h = 1.0 / h
    i, tg, wg, tj, wj = x[0], x[1], x[2], x[3], x[4]
    cmd, wf, tgp, df, xp, xi, wff = ctrl[0], ctrl[1], ctrl[2], ctrl[3], ctrl[4], ctrl[5], ctrl[6]
    nfr = int(ctrl[7])
    V, iref, temp, temp_h = aux[0], aux[1], aux[2], aux[3]
    e_el, e_cu, e_vi, e_co, e_gb, w_ld, w_st = (energy[0], energy[1], energy[2], energy[3],
                                                energy[4], energy[5], energy[6])
    f = 0
    for j in range(m):
        n = n0 + j
        # --- CAN frames due now -------------------------------------------------------------
        if f < nf and frame_ticks[f] == n:
            v = frame_values[f]
            f += 1
            if v == v:  # NaN: hold the last valid command (and stop the feedforward)
                v = rng if v > rng else (-rng if v < -rng else v)
                wff = kff * (v - cmd) / ((n - nfr) * h) if nfr >= 0 else 0.0
                cmd, nfr = v, n
            else:
                wff = 0.0
        # --- measurements ---------------------------------------------------------------------
        tgm = math.floor(tg / qm + 0.5) * qm
        tjm = math.floor(tj / qj + 0.5) * qj
        wf += av * ((tgm - tgp) * inv_h - wf)
        tgp = tgm
        dm = tgm - tjm
        df += ad * (dm - df)
        # --- position PI -> speed request (limited) -------------------------------------------
        err = cmd + df - tgm
        wref = kpp * (err + xp) + wff
        sat = False
        if wref > wmax:
            wref, sat = wmax, True
        elif wref < -wmax:
            wref, sat = -wmax, True
        # --- velocity P + spring-torque feedforward -> current request ------------------------
        tau = kv * (wref - wf) + gff * k * dm
        if tau > tpk:
            tau, sat = tpk, True
        elif tau < -tpk:
            tau, sat = -tpk, True
        ilim = ipk
        if temp > td:
            ilim = ipk - (ipk - icont) * min(1.0, (temp - td) / (tmax - td))
        iref = tau / ktn
        if iref > ilim:
            iref, sat = ilim, True
        elif iref < -ilim:
            iref, sat = -ilim, True
        if not sat:
            xp += kip * err
        # --- current PI with back-EMF feedforward ---------------------------------------------
        ei = iref - i
        vu = kpi * ei + xi + ktn * wf
        V = vbus if vu > vbus else (-vbus if vu < -vbus else vu)
        if V == vu or (vu > vbus) != (ei > 0.0):
            xi += kii * ei
            xi = vbus if xi > vbus else (-vbus if xi < -vbus else xi)
        # --- held nonlinear torques -----------------------------------------------------------
        s = wg / weps
        s = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
        ts = k * (tg - tj)
        tco = s * tc
        tgb = s * gb * (ts if ts > 0.0 else -ts)
        tfr = tco + tgb
        tst = 0.0
        if tj > rng:
            tst = -kst * (tj - rng) - bst * wj
            tst = tst if tst < 0.0 else 0.0
        elif tj < -rng:
            tst = -kst * (tj + rng) - bst * wj
            tst = tst if tst > 0.0 else 0.0
        tjt = load + tst
        # --- Tustin update of the linear plant ------------------------------------------------
        i1 = a00 * i + a01 * tg + a02 * wg + a03 * tj + a04 * wj + b00 * V + b01 * tjt + b02 * tfr
        tg1 = a10 * i + a11 * tg + a12 * wg + a13 * tj + a14 * wj + b10 * V + b11 * tjt + b12 * tfr
        wg1 = a20 * i + a21 * tg + a22 * wg + a23 * tj + a24 * wj + b20 * V + b21 * tjt + b22 * tfr
        tj1 = a30 * i + a31 * tg + a32 * wg + a33 * tj + a34 * wj + b30 * V + b31 * tjt + b32 * tfr
        wj1 = a40 * i + a41 * tg + a42 * wg + a43 * tj + a44 * wj + b40 * V + b41 * tjt + b42 * tfr
        # --- energy at the mid-step state (exact for the trapezoidal update) ------------------
        im = 0.5 * (i + i1)
        wgm = 0.5 * (wg + wg1)
        wjm = 0.5 * (wj + wj1)
        pcu = R * im * im
        e_el += h * V * im
        e_cu += h * pcu
        e_vi += h * (br * wgm * wgm + bj * wjm * wjm)
        e_co += h * tco * wgm
        e_gb += h * tgb * wgm
        w_ld += h * load * wjm
        w_st += h * tst * wjm
        # Two thermal nodes: winding -> housing -> ambient.
        q_wh = (temp - temp_h) / rwh
        temp += h / cth * (pcu - q_wh)
        temp_h += h / chs * (q_wh - (temp_h - tamb) / rha)
        i, tg, wg, tj, wj = i1, tg1, wg1, tj1, wj1
    x[0], x[1], x[2], x[3], x[4] = i, tg, wg, tj, wj
    ctrl[0], ctrl[1], ctrl[2], ctrl[3], ctrl[4], ctrl[5], ctrl[6] = cmd, wf, tgp, df, xp, xi, wff
    ctrl[7] = float(nfr)
    aux[0], aux[1], aux[2], aux[3] = V, iref, temp, temp_h
    energy[0], energy[1], energy[2], energy[3] = e_el, e_cu, e_vi, e_co
    energy[4], energy[5], energy[6] = e_gb, w_ld, w_st
