"""Linear model of the ankle actuator with python-control: plant, drive controller, analysis.

The linear part of :class:`plant_models.actuator.AnkleActuator` as python-control state-space
systems. Sign convention: ankle angle positive = dorsiflexion, torques positive in the dorsiflexion
direction (see :mod:`plant_models.actuator`).

Continuous plant (output-referred, ``N`` gear ratio, ``k_t`` torque constant), states
``x = [i_A, theta_g_rad, omega_g_rad_per_s, theta_j_rad, omega_j_rad_per_s]`` (motor current,
gearbox-output angle and speed, ankle angle and speed), inputs ``u = [V, tau_joint_Nm,
tau_fric_Nm]`` (motor voltage, external torque on the ankle, friction torque opposing the
gearbox output)::

    L di/dt        = V - R i - k_t N omega_g
    J_r domega_g/dt = k_t N i - b_r omega_g - k (theta_g - theta_j) - tau_fric
    J_f domega_j/dt = k (theta_g - theta_j) - b_j omega_j + tau_joint

The discrete plant is ``control.c2d(plant, h, method="tustin")`` at the drive's internal step
``h``. The trapezoidal (Tustin) update is A-stable for the stiff electrical pole and conserves
the quadratic stored energy exactly when powers are evaluated at the mid-step state, which is
what makes the nonlinear simulation's energy bookkeeping close. python-control's Tustin output
matrices refer to a transformed state; we keep the *physical* state (``C = I``, ``D = 0``), which
is the state the trapezoidal update advances.

The drive controller (:func:`drive_controller`) is the exact linear part (no saturation, no
quantisation) of the controller coded in :mod:`plant_models.actuator`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import control
import numpy as np

from plant_models.actuator_params import ActuatorParameters

PLANT_STATES: tuple[str, ...] = (
    "i_A",
    "theta_g_rad",
    "omega_g_rad_per_s",
    "theta_j_rad",
    "omega_j_rad_per_s",
)
PLANT_INPUTS: tuple[str, ...] = ("V", "tau_joint_Nm", "tau_fric_Nm")
CTRL_STATES: tuple[str, ...] = ("w_filt", "theta_g_prev", "defl_filt", "x_pos", "x_cur")


@dataclass(frozen=True)
class DriveGains:
    """Gains of the drive controller derived from :class:`ActuatorParameters`.

    Attributes
    ----------
    kp_cur_V_per_A, ki_cur_V_per_As : float
        Current PI gains.
    kp_pos_per_s : float
        Position gain (output speed request per rad of error), 1/s.
    ki_pos_per_s : float
        Integral gain on the position error, 1/s.
    kv_Nms_per_rad : float
        Velocity gain (output torque per rad/s of speed error).
    a_vel, a_defl : float
        First-order filter coefficients ``1 - exp(-2 pi f h)`` (velocity, deflection).
    """

    kp_cur_V_per_A: float
    ki_cur_V_per_As: float
    kp_pos_per_s: float
    ki_pos_per_s: float
    kv_Nms_per_rad: float
    a_vel: float
    a_defl: float


def drive_gains(params: ActuatorParameters, internal_step_s: float) -> DriveGains:
    """Controller gains for a parameter set and internal step.

    Parameters
    ----------
    params : ActuatorParameters
    internal_step_s : float
        Drive controller period ``h`` (s).

    Returns
    -------
    DriveGains
    """
    w_c = 2.0 * math.pi * params.current_bandwidth_hz
    kp_cur = params.winding_inductance_H * w_c
    ki_cur = params.current_integral_gain_V_per_As or params.winding_resistance_ohm * w_c
    w_p = 2.0 * math.pi * params.pos_bandwidth_hz
    zeta = params.pos_damping_ratio
    kv = 2.0 * zeta * params.reflected_inertia_kg_m2 * w_p
    kp = w_p / (2.0 * zeta)
    a_vel = 1.0 - math.exp(-2.0 * math.pi * params.velocity_filter_hz * internal_step_s)
    if params.deflection_filter_hz > 0.0:
        a_defl = 1.0 - math.exp(-2.0 * math.pi * params.deflection_filter_hz * internal_step_s)
    else:
        a_defl = 1.0
    return DriveGains(kp_cur, ki_cur, kp, params.pos_integral_gain_per_s, kv, a_vel, a_defl)


def plant_matrices(params: ActuatorParameters) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time plant matrices.

    Returns
    -------
    A : ndarray, shape (5, 5)
    B : ndarray, shape (5, 3)
        Columns: voltage, external joint torque, friction torque.
    """
    p = params
    L = p.winding_inductance_H
    R = p.winding_resistance_ohm
    ktn = p.torque_gain_Nm_per_A
    Jr = p.reflected_inertia_kg_m2
    br = p.reflected_viscous_Nms_per_rad
    k = p.spring_stiffness_Nm_per_rad
    Jf = p.foot_inertia_kg_m2
    bj = p.joint_viscous_Nms_per_rad
    A = np.array(
        [
            [-R / L, 0.0, -ktn / L, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0, 0.0],
            [ktn / Jr, -k / Jr, -br / Jr, k / Jr, 0.0],
            [0.0, 0.0, 0.0, 0.0, 1.0],
            [0.0, k / Jf, 0.0, -k / Jf, -bj / Jf],
        ]
    )
    B = np.array(
        [
            [1.0 / L, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [0.0, 0.0, -1.0 / Jr],
            [0.0, 0.0, 0.0],
            [0.0, 1.0 / Jf, 0.0],
        ]
    )
    return A, B


def plant_ss(params: ActuatorParameters) -> control.StateSpace:
    """Continuous plant as a python-control system (outputs = the 5 physical states)."""
    A, B = plant_matrices(params)
    return control.ss(
        A, B, np.eye(5), np.zeros((5, 3)), inputs=list(PLANT_INPUTS),
        outputs=list(PLANT_STATES), states=list(PLANT_STATES), name="plant",
    )


def plant_discrete(params: ActuatorParameters, internal_step_s: float) -> control.StateSpace:
    """Tustin discretisation of the plant at the internal step, physical-state outputs.

    Parameters
    ----------
    params : ActuatorParameters
    internal_step_s : float
        Sample time ``h`` (s).

    Returns
    -------
    control.StateSpace
        Discrete system with ``A_d, B_d`` from ``control.c2d(..., "tustin")``, ``C = I``,
        ``D = 0``: ``x[n+1] = A_d x[n] + B_d u[n]`` is the trapezoidal update with ``u`` held.
    """
    sysd = control.c2d(plant_ss(params), internal_step_s, method="tustin")
    return control.ss(
        sysd.A, sysd.B, np.eye(5), np.zeros((5, 3)), internal_step_s,
        inputs=list(PLANT_INPUTS), outputs=list(PLANT_STATES), states=list(PLANT_STATES),
        name="plant_d",
    )


def drive_controller(
    params: ActuatorParameters, internal_step_s: float, break_at: str | None = None,
    comm_step_s: float = 1e-3,
) -> control.StateSpace:
    """Discrete linear drive controller (the unsaturated, unquantised law of the drive).

    Per internal tick, with measurements of the current tick::

        w      = (1 - a_v) w_prev + a_v (theta_g - theta_g_prev) / h      speed estimate
        d      = theta_g - theta_j;   d_f = (1 - a_d) d_f_prev + a_d d     spring deflection
        e      = theta_cmd + d_f - theta_g                                 position error
        w_ff   = g_v (theta_cmd[n] - theta_cmd[n - M]) / (M h)            speed feedforward
        w_ref  = kp (e + x_pos) + w_ff;   x_pos += ki h e                  position PI
        tau    = kv (w_ref - w) + g_ff k d                                 + spring feedforward
        i_ref  = tau / (k_t N)
        V      = kp_i (i_ref - i) + x_cur + k_t N w;   x_cur += ki_i h (i_ref - i)

    Parameters
    ----------
    params : ActuatorParameters
    internal_step_s : float
    break_at : {None, "omega_ref", "voltage"}
        Cut the loop for margin analysis: ``"omega_ref"`` adds input ``omega_ref_in`` (used
        instead of the computed speed request) and output ``omega_ref_out`` (the computed one).
        ``"voltage"`` needs no change (the controller output is the plant input).
    comm_step_s : float
        Command frame period ``M h``: with frames every ``M`` ticks the drive's frame-difference
        speed feedforward equals the ``M``-tick difference of the held command.

    Returns
    -------
    control.StateSpace
        Inputs ``theta_cmd, i_A, theta_g_rad, theta_j_rad`` (+ ``omega_ref_in``); outputs
        ``V`` (+ ``omega_ref_out``); states :data:`CTRL_STATES` then ``M`` command delays.
    """
    h = internal_step_s
    M = max(1, int(round(comm_step_s / h)))
    g = drive_gains(params, h)
    ktn = params.torque_gain_Nm_per_A
    k = params.spring_stiffness_Nm_per_rad
    cut = break_at == "omega_ref"
    nx, nu = 5 + M, 5 if cut else 4
    n = nx + nu

    def e(j: int) -> np.ndarray:
        v = np.zeros(n)
        v[j] = 1.0
        return v

    s_w, s_p, s_d, s_xp, s_xi = (e(j) for j in range(5))
    u_cmd, u_i, u_tg, u_tj = (e(nx + j) for j in range(4))
    delays = [e(5 + j) for j in range(M)]
    w_ff = params.velocity_feedforward_gain * (u_cmd - delays[-1]) / (M * h)
    w = (1.0 - g.a_vel) * s_w + g.a_vel * (u_tg - s_p) / h
    d = u_tg - u_tj
    d_f = (1.0 - g.a_defl) * s_d + g.a_defl * d
    err = u_cmd + d_f - u_tg
    w_ref_out = g.kp_pos_per_s * (err + s_xp)
    w_ref = e(nx + 4) if cut else w_ref_out + w_ff
    tau = g.kv_Nms_per_rad * (w_ref - w) + params.torque_feedforward_gain * k * d
    i_ref = tau / ktn
    e_i = i_ref - u_i
    volt = g.kp_cur_V_per_A * e_i + s_xi + ktn * w
    nxt = [w, u_tg, d_f, s_xp + g.ki_pos_per_s * h * err, s_xi + g.ki_cur_V_per_As * h * e_i]
    nxt += [u_cmd] + delays[:-1]
    AB = np.vstack(nxt)
    outs = [volt, w_ref_out] if cut else [volt]
    CD = np.vstack(outs)
    inputs = ["theta_cmd", "i_A", "theta_g_rad", "theta_j_rad"] + (["omega_ref_in"] if cut else [])
    outputs = ["V"] + (["omega_ref_out"] if cut else [])
    return control.ss(
        AB[:, :nx], AB[:, nx:], CD[:, :nx], CD[:, nx:], h, inputs=inputs, outputs=outputs,
        states=list(CTRL_STATES) + [f"cmd_delay{j + 1}" for j in range(M)], name="drive",
    )


def closed_loop(
    params: ActuatorParameters, internal_step_s: float, latency_ticks: int = 0
) -> control.StateSpace:
    """Discrete closed loop from the ankle command (and load) to the plant states and voltage.

    Parameters
    ----------
    params : ActuatorParameters
    internal_step_s : float
    latency_ticks : int
        Pure delay of the command path in internal ticks (the CAN latency), ``z^-latency``.

    Returns
    -------
    control.StateSpace
        Inputs ``theta_cmd_host, tau_joint_Nm``; outputs the 5 plant states, then ``V``.
    """
    h = internal_step_s
    plant = plant_discrete(params, h)
    drive = drive_controller(params, h)
    systems = [plant, drive]
    if latency_ticks > 0:
        num = [1.0]
        den = [1.0] + [0.0] * latency_ticks
        delay = control.tf2ss(control.tf(num, den, h))
        delay = control.ss(delay.A, delay.B, delay.C, delay.D, h, inputs=["theta_cmd_host"],
                           outputs=["theta_cmd"], name="can")
        systems.append(delay)
        inplist = ["theta_cmd_host", "tau_joint_Nm"]
    else:
        inplist = ["theta_cmd", "tau_joint_Nm"]
    return control.interconnect(
        systems, inplist=inplist, outlist=list(PLANT_STATES) + ["V"],
        inputs=["theta_cmd_host", "tau_joint_Nm"], ignore_inputs=["tau_fric_Nm"],
        name="closed_loop",
    )


def loop_gain(params: ActuatorParameters, internal_step_s: float, where: str) -> control.StateSpace:
    """Open-loop gain with the loop cut at ``where`` (negative-feedback convention).

    Parameters
    ----------
    where : {"omega_ref", "voltage"}
        ``"omega_ref"``: the ankle-angle (outer position) loop, cut at the speed request, with
        the velocity and current loops closed. ``"voltage"``: all loops, cut at the plant input.

    Returns
    -------
    control.StateSpace
        SISO ``L(z)`` such that the closed loop is stable iff ``1 + L`` has its zeros inside the
        unit circle; use with ``control.stability_margins``.
    """
    h = internal_step_s
    plant = plant_discrete(params, h)
    if where == "omega_ref":
        drive = drive_controller(params, h, break_at="omega_ref")
        sys = control.interconnect(
            [plant, drive], inplist=["omega_ref_in"], outlist=["omega_ref_out"],
            ignore_inputs=["tau_fric_Nm", "tau_joint_Nm", "theta_cmd"],
        )
    elif where == "voltage":
        drive = drive_controller(params, h)
        plant_v = control.ss(plant.A, plant.B, plant.C, plant.D, h, inputs=["V_in", "tj", "tf"],
                             outputs=list(PLANT_STATES))
        sys = control.interconnect(
            [plant_v, drive], inplist=["V_in"], outlist=["V"], ignore_inputs=["tj", "tf",
                                                                            "theta_cmd"],
        )
    else:
        raise ValueError(f"where: expected 'omega_ref' or 'voltage', got {where!r}")
    # The real connection is positive (in = out), so L = -G for negative-feedback margins.
    return control.ss(sys.A, sys.B, -sys.C, -sys.D, h)


def analyse(params: ActuatorParameters, internal_step_s: float = 2e-4,
            latency_ticks: int = 0) -> dict:
    """Bandwidth, margins and step figures of the ankle-angle loop.

    Parameters
    ----------
    params : ActuatorParameters
    internal_step_s : float
    latency_ticks : int
        CAN latency in internal ticks, included in the step / frequency response to the host
        command (it does not change the drive's feedback loop, hence not the margins).

    Returns
    -------
    dict
        ``bandwidth_hz`` (-3 dB of command -> ankle angle), ``peak_gain_db``,
        ``gain_margin_db``, ``phase_margin_deg``, crossover frequencies (Hz), the same margins
        at the plant input, ``closed_loop_stable``, ``step_overshoot_pct``,
        ``step_rise_time_s`` (10-90 %), ``step_settling_time_s``, ``max_pole_radius``: these
        command-response figures are of the feedback loops alone (speed feedforward off, the
        usual definition); the same with the feedforward carry ``_with_feedforward``. The
        feedforward does not enter the feedback loop, so the margins are the same for both.
    """
    out = _command_response(replace(params, velocity_feedforward_gain=0.0), internal_step_s,
                            latency_ticks)
    with_ff = _command_response(params, internal_step_s, latency_ticks)
    for key, val in with_ff.items():
        if key not in ("closed_loop_stable", "max_pole_radius", "dc_gain"):
            out[f"{key}_with_feedforward"] = val
    for where, tag in (("omega_ref", ""), ("voltage", "plant_input_")):
        gm, pm, _, wpc, wgc, _ = control.stability_margins(
            loop_gain(params, internal_step_s, where), returnall=False)
        out[f"{tag}gain_margin_db"] = float(20 * np.log10(gm)) if np.isfinite(gm) else math.inf
        out[f"{tag}phase_margin_deg"] = float(pm)
        out[f"{tag}phase_crossover_hz"] = float(wpc / (2 * math.pi))
        out[f"{tag}gain_crossover_hz"] = float(wgc / (2 * math.pi))
    return out


def _command_response(params: ActuatorParameters, h: float, latency_ticks: int) -> dict:
    cl = closed_loop(params, h, latency_ticks)
    siso = cl[PLANT_STATES.index("theta_j_rad"), 0]
    f_hz = np.logspace(-1, math.log10(0.49 / h), 2000)
    mag = np.abs(siso(np.exp(1j * 2 * math.pi * f_hz * h)))
    dc = abs(siso(1.0 + 0j))
    below = np.nonzero(mag < dc / math.sqrt(2.0))[0]
    bandwidth = float(f_hz[below[0]]) if below.size else float("inf")
    poles = control.poles(cl)
    out = {
        "bandwidth_hz": bandwidth,
        "dc_gain": float(dc),
        "peak_gain_db": float(20 * np.log10(mag.max() / dc)),
        "closed_loop_stable": bool(np.all(np.abs(poles) < 1.0)),
        "max_pole_radius": float(np.abs(poles).max()),
    }
    t = np.arange(0, 0.5, h)
    resp = control.step_response(siso, t)
    info = control.step_info(resp.outputs, t, SettlingTimeThreshold=0.02)
    out["step_overshoot_pct"] = float(info["Overshoot"])
    out["step_rise_time_s"] = float(info["RiseTime"])
    out["step_settling_time_s"] = float(info["SettlingTime"])
    return out


def frequency_response(params: ActuatorParameters, freqs_hz: np.ndarray,
                       internal_step_s: float = 2e-4, latency_ticks: int = 0) -> np.ndarray:
    """Complex response command -> ankle angle at given frequencies.

    Parameters
    ----------
    freqs_hz : ndarray, shape (n,)

    Returns
    -------
    ndarray, shape (n,), complex
    """
    cl = closed_loop(params, internal_step_s, latency_ticks)
    siso = cl[PLANT_STATES.index("theta_j_rad"), 0]
    z = np.exp(1j * 2 * math.pi * np.asarray(freqs_hz, dtype=float) * internal_step_s)
    return np.asarray(siso(z))
