"""Powered ankle actuator: motor, gearbox, series elastic spring, drive controller, CAN link.

Sign convention (the one place it is stated): **ankle angle positive = dorsiflexion** (as the
gait data's ``ankle_angle_deg``); every torque is positive in the dorsiflexion direction. The
gait's ``ankle_moment_Nmm_per_kg`` is the *internal* moment, positive = plantarflexor. During
stance the ground pushes the foot into dorsiflexion and the (biological or prosthetic) ankle
balances it with a plantarflexor moment; so the external load on the prosthesis joint is a
*dorsiflexing* torque ``load_torque_Nm = ankle_moment_Nmm_per_kg * body_mass_kg / 1000``
(positive = dorsiflexing), and in quasi-static stance the spring torque is ``-load_torque_Nm``.

Physics (output-referred, see :mod:`plant_models.actuator_linear` for the equations): motor
current with winding resistance and inductance, back-EMF, rotor inertia reflected through the
gearbox, viscous and Coulomb friction, gearbox losses as a load-proportional friction (forward
efficiency exactly ``gearbox_efficiency``, never negative), the series spring between gearbox
output and ankle, the foot's inertia and joint damping, hard stops beyond the range, motor
voltage (bus), current (peak, thermally derated to continuous), speed and range limits, encoder
quantisation, and a two-node (winding, housing) temperature. The linear part is advanced with the
Tustin matrices from ``control.c2d``; friction, hard-stop and load torques are held over each
internal step. Powers are integrated at the mid-step state, for which the trapezoidal update
conserves the stored energy exactly: the energy bookkeeping closes to rounding error.

Drive controller, at the internal rate (default 0.2 ms = 5 kHz): position PI on the error
``theta_cmd + deflection - theta_motor`` (spring-deflection feedback: equals the ankle-angle
error) giving a speed request (limited to the speed limit), a velocity P loop with feedforward of
the spring torque measured from the deflection, a speed feedforward from the difference of
the last two command frames over their arrival interval, and a current PI with back-EMF feedforward,
with anti-windup. Commands reach it through :class:`plant_models.can_link.CanLink`.

Timing (what the co-simulation tests rely on): ``step(dt_s, ...)`` sends the command at the
step's start tick ``n``; it is used by the drive from tick ``n + ceil(latency / h)`` on (plus
jitter, rounded up likewise), with no other delay; with zero latency it acts from the first tick
of this very step. Telemetry is sampled at the end of the step and reaches the host after the
same kind of delay; the host holds the last telemetry frame it received. A NaN command is
transmitted but ignored by the drive (it holds the last valid command); infinite commands are
clipped to the range.
"""

from __future__ import annotations

import math

import numpy as np

from plant_models.actuator_kernel import advance, due_frames, pack_params
from plant_models.actuator_linear import drive_gains, plant_discrete
from plant_models.actuator_params import ActuatorParameters
from plant_models.can_link import CanLink
from plant_models.errors import PlantValueError

DEG = math.pi / 180.0
MAX_LOAD_NM = 2000.0
"""External load magnitude limit (N.m): far beyond any human load, keeps the model bounded."""

_ENERGY_KEYS: tuple[str, ...] = (
    "electrical_energy_J",
    "copper_loss_J",
    "viscous_loss_J",
    "coulomb_loss_J",
    "gearbox_loss_J",
    "load_work_J",
    "hard_stop_work_J",
)
_TEL_KEYS: tuple[str, ...] = (
    "telemetry_ankle_angle_deg",
    "telemetry_ankle_velocity_dps",
    "telemetry_spring_torque_Nm",
    "telemetry_motor_current_A",
    "telemetry_motor_temperature_C",
)
_STATE_SHAPES: dict[str, tuple[int, ...]] = {
    "plant": (5,), "ctrl": (8,), "aux": (5,), "energy": (len(_ENERGY_KEYS),), "tick": (1,),
    "telemetry": (len(_TEL_KEYS) + 1,),
}
"""Shapes of the actuator's own state arrays (:meth:`AnkleActuator.get_state`)."""


class AnkleActuator:
    """Nonlinear simulation of the ankle actuator with its drive and CAN link.

    Parameters
    ----------
    params : ActuatorParameters
    can_latency_s, can_jitter_s, can_loss_probability : float
        CAN link settings (see :class:`CanLink`).
    seed : int
        Seed of the link's random generator (jitter, losses).
    internal_step_s : float
        Drive controller / integration step ``h`` (s). ``step`` durations must be whole
        multiples of it.
    can_bus_rate_bps : float
        Bus bit rate.
    can_burst_s : float
        Loss-burst duration (s).
    initial_angle_deg : float
        Ankle angle at rest after :meth:`reset` (deg).
    """

    def __init__(
        self,
        params: ActuatorParameters | None = None,
        can_latency_s: float = 0.001,
        can_jitter_s: float = 0.0,
        can_loss_probability: float = 0.0,
        seed: int = 0,
        internal_step_s: float = 0.0002,
        can_bus_rate_bps: float = 1e6,
        can_burst_s: float = 0.0,
        initial_angle_deg: float = 0.0,
    ) -> None:
        self.params = params if params is not None else ActuatorParameters()
        if not isinstance(self.params, ActuatorParameters):
            raise PlantValueError(f"params: expected ActuatorParameters, got {type(params)}")
        if not (isinstance(internal_step_s, (int, float)) and 1e-6 <= internal_step_s <= 1e-2):
            raise PlantValueError(
                f"internal_step_s: expected a number in [1e-6, 1e-2] s, got {internal_step_s!r}"
            )
        self.h = float(internal_step_s)
        self.link = CanLink(
            self.h,
            latency_s=can_latency_s,
            jitter_s=can_jitter_s,
            bus_rate_bps=can_bus_rate_bps,
            loss_probability=can_loss_probability,
            burst_s=can_burst_s,
            seed=seed,
        )
        self._seed = seed
        self._initial_angle_rad = float(initial_angle_deg) * DEG
        self._build()
        self.reset()

    # setup -------------------------------------------------------------------------------------
    def _build(self) -> None:
        p, h = self.params, self.h
        sysd = plant_discrete(p, h)
        self.Ad = np.array(sysd.A)
        self.Bd = np.array(sysd.B)
        g = drive_gains(p, h)
        self.gains = g
        n = p.gear_ratio
        self._c = dict(
            h=h,
            ktn=p.torque_gain_Nm_per_A,
            k=p.spring_stiffness_Nm_per_rad,
            R=p.winding_resistance_ohm,
            br=p.reflected_viscous_Nms_per_rad,
            bj=p.joint_viscous_Nms_per_rad,
            tc=p.motor_coulomb_Nm * n,
            gb=1.0 / p.gearbox_efficiency - 1.0,
            weps=p.friction_smoothing_rad_per_s,
            qm=2.0 * math.pi / 2**p.motor_encoder_bits / n,
            qj=2.0 * math.pi / 2**p.joint_encoder_bits,
            rng=p.range_deg * DEG,
            kst=p.hard_stop_stiffness_Nm_per_rad,
            bst=p.hard_stop_damping_Nms_per_rad,
            vbus=p.bus_voltage_V,
            ipk=p.peak_current_A,
            icont=p.continuous_current_A,
            tpk=p.output_peak_torque_Nm,
            wmax=p.max_output_speed_rad_per_s,
            td=p.derate_start_C,
            tmax=p.max_winding_C,
            tamb=p.ambient_C,
            rwh=p.winding_housing_resistance_K_per_W,
            rha=p.thermal_resistance_K_per_W - p.winding_housing_resistance_K_per_W,
            cth=p.thermal_capacitance_J_per_K,
            chs=p.housing_capacitance_J_per_K,
            kpi=g.kp_cur_V_per_A,
            kii=g.ki_cur_V_per_As * h,
            kpp=g.kp_pos_per_s,
            kip=g.ki_pos_per_s * h,
            kv=g.kv_Nms_per_rad,
            av=g.a_vel,
            ad=g.a_defl,
            gff=p.torque_feedforward_gain,
            kff=p.velocity_feedforward_gain,
        )
        self._params = pack_params(self.Ad.ravel(), self.Bd.ravel(), self._c)
        # Command frames delivered within one step (at most the link's queue length).
        self._frame_ticks = np.empty(self.link.max_queue, dtype=np.int64)
        self._frame_values = np.empty(self.link.max_queue)
        self._stored_coef = (p.winding_inductance_H, p.reflected_inertia_kg_m2,
                             p.foot_inertia_kg_m2)
        # Load the compiled loop now (from numba's cache; compiled once per machine), not in
        # the first step of a real-time run. No ticks: the state is not touched.
        advance(np.zeros(5), np.zeros(8), np.zeros(4), np.zeros(len(_ENERGY_KEYS)),
                self._params, 0.0, 0, 0, self._frame_ticks, self._frame_values, 0)

    def reset(self) -> None:
        """Back to rest at the initial angle: empty link, zero energies, rng re-seeded."""
        th = self._initial_angle_rad
        self.link.rng = np.random.default_rng(self._seed)
        self.link.reset()
        # State arrays, advanced in place by the compiled loop (layout in actuator_kernel).
        self._x = np.array([0.0, th, 0.0, th, 0.0])  # i, theta_g, omega_g, theta_j, omega_j
        qm = self._c["qm"]
        self._ctrl = np.array([th, 0.0, math.floor(th / qm + 0.5) * qm, 0.0, 0.0, 0.0, 0.0, -1.0])
        # ctrl: cmd_rad, w_filt, theta_g_prev_meas, defl_filt, x_pos, x_cur, w_ff, frame tick
        # last V, last i_ref, winding and housing temperature
        self._aux = np.array([0.0, 0.0, self.params.ambient_C, self.params.ambient_C])
        self._energy = np.zeros(len(_ENERGY_KEYS))
        self._tick = 0
        self._tel = [math.nan] * len(_TEL_KEYS) + [-1.0]  # + sample tick
        self._last_load = 0.0

    # simulation ------------------------------------------------------------------------------
    def step(self, dt_s: float, ankle_angle_cmd_deg: float, load_torque_Nm: float) -> dict:
        """Advance by ``dt_s`` (a whole number of internal steps).

        Parameters
        ----------
        dt_s : float
            Communication step (s), a positive multiple of ``internal_step_s``.
        ankle_angle_cmd_deg : float
            Ankle-angle command sent by the host at the start of this step (deg, + dorsiflexion).
            NaN: the drive keeps its last valid command.
        load_torque_Nm : float
            External torque on the ankle (N.m, + dorsiflexing = ankle moment x mass); held over
            the step; NaN counts as 0; limited to +-:data:`MAX_LOAD_NM`.

        Returns
        -------
        dict
            Ground truth at the end of the step (``ankle_angle_deg``, ``ankle_velocity_dps``,
            ``motor_angle_deg`` (gearbox output), ``spring_deflection_deg``,
            ``spring_torque_Nm``, ``motor_current_A``, ``current_command_A``,
            ``motor_voltage_V``, ``motor_speed_rad_per_s`` (motor shaft),
            ``motor_temperature_C``, ``drive_command_deg``), cumulative energies
            (``electrical_energy_J`` at the motor terminals, ``mechanical_energy_out_J`` =
            work done on the environment, ``copper_loss_J``, ``viscous_loss_J``,
            ``coulomb_loss_J``, ``gearbox_loss_J``, ``hard_stop_work_J``,
            ``stored_energy_J``), telemetry as received by the host over CAN
            (``telemetry_*``, ``telemetry_age_s``; NaN before the first frame) and link
            counters (``frames_sent``, ``frames_lost``).
        """
        h = self.h
        m = int(round(dt_s / h)) if math.isfinite(dt_s) else 0
        if m < 1 or abs(m * h - dt_s) > 1e-9 * max(1.0, dt_s) + 1e-12:
            raise PlantValueError(
                f"dt_s: expected a positive multiple of internal_step_s={h}, got {dt_s!r}"
            )
        c = self._c
        cmd_rad = ankle_angle_cmd_deg * DEG
        link = self.link
        n0 = self._tick
        link.send("cmd", n0, (cmd_rad,))
        load = load_torque_Nm
        if load != load:
            load = 0.0
        load = min(MAX_LOAD_NM, max(-MAX_LOAD_NM, load))
        self._last_load = load

        queue = link.queues["cmd"]
        if len(queue) > self._frame_ticks.shape[0]:  # only after set_state with a long queue
            self._frame_ticks = np.empty(len(queue), dtype=np.int64)
            self._frame_values = np.empty(len(queue))
        nf = due_frames(queue, n0, m, self._frame_ticks, self._frame_values)
        advance(self._x, self._ctrl, self._aux, self._energy, self._params, load, n0, m,
                self._frame_ticks, self._frame_values, nf)
        i, tg, wg, tj, wj = self._x.tolist()
        cmd = float(self._ctrl[0])
        V, iref, temp = self._aux[:3].tolist()
        e_el, e_cu, e_vi, e_co, e_gb, w_ld, w_st = self._energy.tolist()
        k, qm, qj = c["k"], c["qm"], c["qj"]
        n_end = n0 + m
        self._tick = n_end
        # --- telemetry: drive measurements at the end of the step, through the link -------------
        tjm = math.floor(tj / qj + 0.5) * qj
        tgm = math.floor(tg / qm + 0.5) * qm
        link.send("tel", n_end, (tjm / DEG, wj / DEG, k * (tgm - tjm), i, temp, float(n_end)))
        frame = link.receive("tel", n_end)
        if frame is not None:
            self._tel = list(frame)
        tel = self._tel
        defl = tg - tj
        ind, inertia, foot = self._stored_coef
        stored = 0.5 * (
            ind * i * i
            + inertia * wg * wg
            + foot * wj * wj
            + k * defl * defl
        )
        return {
            "time_s": n_end * h,
            "ankle_angle_deg": tj / DEG,
            "ankle_velocity_dps": wj / DEG,
            "motor_angle_deg": tg / DEG,
            "spring_deflection_deg": defl / DEG,
            "spring_torque_Nm": k * defl,
            "motor_current_A": i,
            "current_command_A": iref,
            "motor_voltage_V": V,
            "motor_speed_rad_per_s": wg * self.params.gear_ratio,
            "motor_temperature_C": temp,
            "drive_command_deg": cmd / DEG,
            "load_torque_Nm": load,
            "electrical_energy_J": e_el,
            "mechanical_energy_out_J": -w_ld,
            "copper_loss_J": e_cu,
            "viscous_loss_J": e_vi,
            "coulomb_loss_J": e_co,
            "gearbox_loss_J": e_gb,
            "hard_stop_work_J": w_st,
            "stored_energy_J": stored,
            "telemetry_ankle_angle_deg": tel[0],
            "telemetry_ankle_velocity_dps": tel[1],
            "telemetry_spring_torque_Nm": tel[2],
            "telemetry_motor_current_A": tel[3],
            "telemetry_motor_temperature_C": tel[4],
            "telemetry_age_s": (n_end - tel[5]) * h if tel[5] >= 0 else math.nan,
            "frames_sent": link.sent["cmd"] + link.sent["tel"],
            "frames_lost": link.lost["cmd"] + link.lost["tel"],
        }

    # state -------------------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        """Simulated time (s), ``tick * internal_step_s``."""
        return self._tick * self.h

    def get_state(self) -> dict[str, np.ndarray]:
        """Full state as arrays (plant, drive, energies, telemetry, CAN queues and rng).

        Returns
        -------
        dict[str, ndarray]
            ``plant`` (5,), ``ctrl`` (8,), ``aux`` (5,), ``energy`` (7,), ``tick`` (1,) int64,
            ``telemetry`` (6,), and ``can_*`` arrays from :meth:`CanLink.get_state`.
        """
        out = {
            "plant": self._x.copy(),
            "ctrl": self._ctrl.copy(),
            "aux": np.append(self._aux, self._last_load),
            "energy": self._energy.copy(),
            "tick": np.array([self._tick], dtype=np.int64),
            "telemetry": np.array(self._tel, dtype=float),
        }
        for key, val in self.link.get_state().items():
            out[f"can_{key}"] = val
        return out

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore a state from :meth:`get_state` exactly (the input is not modified).

        Raises
        ------
        PlantValueError
            If a key is missing or an array has the wrong shape (the compiled loop would
            otherwise read past its end).
        """
        arrays = {}
        for key, shape in _STATE_SHAPES.items():
            if key not in state:
                raise PlantValueError(f"state: missing key {key!r}")
            arr = np.array(state[key], dtype=np.int64 if key == "tick" else float)  # a copy
            if arr.shape != shape:
                raise PlantValueError(f"state[{key!r}]: expected shape {shape}, got {arr.shape}")
            arrays[key] = arr
        self._x, self._ctrl = arrays["plant"], arrays["ctrl"]
        self._aux, self._last_load = arrays["aux"][:4].copy(), float(arrays["aux"][4])
        self._energy = arrays["energy"]
        self._tick = int(arrays["tick"][0])
        self._tel = [float(v) for v in arrays["telemetry"]]
        self.link.set_state({k[4:]: v for k, v in state.items() if k.startswith("can_")})
