"""Parameters of the powered ankle actuator (motor, gearbox, series spring, drive controller).

Defaults describe a powered ankle of the Open Source Leg (OSL) class. Where a default comes from
the issue's figures for that class it says "OSL class"; where it is an engineering assumption
(nothing measured behind it) it says "ASSUMPTION". All quantities are SI unless the name says
otherwise; "output-referred" means expressed at the gearbox output (ankle side of the gearbox).

Sign convention (shared with :mod:`plant_models.actuator`): ankle angle positive = dorsiflexion;
torques positive in the dorsiflexion direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from plant_models.errors import PlantValueError

_NONNEGATIVE = {
    "motor_viscous_Nms_per_rad",
    "motor_coulomb_Nm",
    "joint_viscous_Nms_per_rad",
    "hard_stop_damping_Nms_per_rad",
    "pos_integral_gain_per_s",
    "current_integral_gain_V_per_As",
    "torque_feedforward_gain",
    "velocity_feedforward_gain",
    "deflection_filter_hz",
}
_FRACTION = {"gearbox_efficiency"}
_INTEGER = {"motor_encoder_bits", "joint_encoder_bits"}


@dataclass(frozen=True)
class ActuatorParameters:
    """Physical and drive-controller parameters of the ankle actuator.

    Parameters
    ----------
    gear_ratio : float
        Transmission ratio motor : output, OSL class (about 41.5:1).
    gearbox_efficiency : float
        Forward (motor drives load) efficiency in (0, 1]. ASSUMPTION (0.9, typical of a belt +
        planetary / ball-screw stage). Modelled as a load-proportional friction torque at the
        output of magnitude ``(1/eta - 1) * |spring torque|``, always opposing motion, so that
        the forward efficiency is exactly ``eta`` and losses are never negative.
    torque_constant_Nm_per_A : float
        Motor torque constant (= back-EMF constant in V.s/rad, SI), OSL class 0.11-0.14; 0.14 gives
        ``0.14 * 25 A * 41.5 = 145 N.m`` at the output (the issue's peak torque, ideal gearbox).
    winding_resistance_ohm : float
        Winding resistance, OSL class (0.38 ohm). Held constant (no temperature coefficient).
    winding_inductance_H : float
        Winding inductance. ASSUMPTION (0.14 mH; electrical time constant 0.37 ms).
    bus_voltage_V : float
        Supply voltage, OSL class (33 V). Motor terminal voltage is limited to +-this.
    continuous_current_A, peak_current_A : float
        Current limits, OSL class (5 A / 25 A). The drive allows the peak current while the
        winding is cool and derates linearly to the continuous current between
        ``derate_start_C`` and ``max_winding_C``.
    output_peak_torque_Nm : float
        Limit of the drive's torque request at the output, OSL class (145 N.m).
    max_output_speed_rad_per_s : float
        Drive speed limit at the output, OSL class (about 6 rad/s). The no-load speed at the bus
        voltage is ``bus_voltage_V / (torque_constant * gear_ratio)`` = 5.7 rad/s with defaults,
        so the voltage limit bites first.
    rotor_inertia_kg_m2 : float
        Rotor (plus first gear stage) inertia at the motor. ASSUMPTION (1.2e-4 kg.m^2; reflected
        to the output ``J * N^2`` = 0.21 kg.m^2).
    motor_viscous_Nms_per_rad : float
        Viscous friction at the motor. ASSUMPTION (5e-5 N.m.s/rad).
    motor_coulomb_Nm : float
        Coulomb friction at the motor. ASSUMPTION (0.02 N.m; 0.83 N.m at the output).
    friction_smoothing_rad_per_s : float
        Output speed below which Coulomb and gearbox friction ramp linearly through zero
        (numerical regularisation of ``sign``). ASSUMPTION (0.05 rad/s).
    spring_stiffness_Nm_per_rad : float
        Series elastic spring between gearbox output and ankle joint (a few hundred N.m/rad;
        600 here: 9 deg deflection at a 92 N.m walking peak).
    foot_inertia_kg_m2 : float
        Inertia of the output link (prosthetic foot, pylon adapter, shell) about the ankle axis.
        ASSUMPTION (0.01 kg.m^2).
    joint_viscous_Nms_per_rad : float
        Viscous damping at the ankle (bearing, foot keel, shoe). ASSUMPTION (0.3 N.m.s/rad,
        damping ratio 0.06 of the ~39 Hz spring-foot mode). With much less (0.05) that mode is
        nearly undamped and the ankle-angle loop's margins collapse: the drive cannot damp it,
        the reflected rotor inertia being 20x the foot's.
    range_deg : float
        Ankle range of motion +-range, OSL class (30 deg). Commands are clipped to it; hard stops
        act beyond it.
    hard_stop_stiffness_Nm_per_rad, hard_stop_damping_Nms_per_rad : float
        Hard-stop spring / damper acting beyond the range (only while penetrating). ASSUMPTION.
    motor_encoder_bits, joint_encoder_bits : int
        Encoder resolution in bits per revolution (motor shaft / ankle joint). ASSUMPTION (14-bit
        absolute magnetic encoders, as is common on this class of drive).
    ambient_C, max_winding_C, derate_start_C : float
        Ambient, maximum winding and derating-start temperatures. ASSUMPTION (25 / 125 / 100 C).
    thermal_resistance_K_per_W : float
        Total winding-to-ambient thermal resistance. Chosen so that the continuous current gives
        the maximum winding temperature in steady state: ``(125 - 25) / (0.38 * 5**2)`` =
        10.5 K/W.
    winding_housing_resistance_K_per_W : float
        The winding-to-housing part of it; the rest is housing-to-ambient. ASSUMPTION (2 K/W,
        the order of magnitude of frameless BLDC datasheets, e.g. 1-3 K/W).
    thermal_time_constant_s : float
        Winding thermal time constant ``R_wh C_w``. ASSUMPTION (40 s).
    housing_time_constant_s : float
        Housing thermal time constant ``R_ha C_h``. ASSUMPTION (900 s; motor datasheets give
        several hundred to a few thousand seconds). A single 60 s node, as first modelled, let
        the winding overheat and derate within 30 s of walking at 1.3 m/s - not what a real
        drive of this class does, since the continuous rating is a steady-state figure.
    current_bandwidth_hz : float
        Crossover of the current PI loop (gains ``Kp = L w``, ``Ki = R w``).
    pos_bandwidth_hz : float
        Position-loop design frequency ``f`` at the output: the velocity gain is
        ``2 zeta J_out (2 pi f)`` and the position gain ``(2 pi f) / (2 zeta)``. Chosen by
        measurement on the walker's ankle trajectory under its load at 1 ms CAN latency
        (mean subject, 1.1 m/s): 10 Hz gave 1.10 deg RMSE (closed-loop bandwidth 10.3 Hz, gain
        margin 10.8 dB); 12 Hz gives 0.84 deg (13.2 Hz, 7.1 dB, phase margin 65 deg); 14 Hz
        0.67 deg but only 4.0 dB of gain margin.
    pos_damping_ratio : float
        Damping ratio ``zeta`` of the position-loop design.
    pos_integral_gain_per_s : float
        Integral gain on the position error (1/s), relative to the position gain's output.
    current_integral_gain_V_per_As : float
        Override of the current-loop integral gain; 0 means ``R * w``.
    velocity_filter_hz : float
        Cut-off of the first-order filter on the differentiated motor encoder.
    deflection_filter_hz : float
        Cut-off of the first-order filter on the spring deflection added to the motor position
        reference (spring-deflection feedback); 0 disables the filter (pass-through).
    torque_feedforward_gain : float
        Fraction of the spring torque (measured from the deflection) fed forward to the current
        request (1 = full load compensation, what SEA drives do).
    velocity_feedforward_gain : float
        Gain of the command-speed feedforward (difference of the last two command frames over
        their arrival interval) added to the speed request; 0 disables it.
    """

    gear_ratio: float = 41.5
    gearbox_efficiency: float = 0.9
    torque_constant_Nm_per_A: float = 0.14
    winding_resistance_ohm: float = 0.38
    winding_inductance_H: float = 1.4e-4
    bus_voltage_V: float = 33.0
    continuous_current_A: float = 5.0
    peak_current_A: float = 25.0
    output_peak_torque_Nm: float = 145.0
    max_output_speed_rad_per_s: float = 6.0
    rotor_inertia_kg_m2: float = 1.2e-4
    motor_viscous_Nms_per_rad: float = 5e-5
    motor_coulomb_Nm: float = 0.02
    friction_smoothing_rad_per_s: float = 0.05
    spring_stiffness_Nm_per_rad: float = 600.0
    foot_inertia_kg_m2: float = 0.01
    joint_viscous_Nms_per_rad: float = 0.3
    range_deg: float = 30.0
    hard_stop_stiffness_Nm_per_rad: float = 3000.0
    hard_stop_damping_Nms_per_rad: float = 5.0
    motor_encoder_bits: int = 14
    joint_encoder_bits: int = 14
    ambient_C: float = 25.0
    max_winding_C: float = 125.0
    derate_start_C: float = 100.0
    thermal_resistance_K_per_W: float = 10.5
    winding_housing_resistance_K_per_W: float = 2.0
    thermal_time_constant_s: float = 40.0
    housing_time_constant_s: float = 900.0
    current_bandwidth_hz: float = 300.0
    pos_bandwidth_hz: float = 12.0
    pos_damping_ratio: float = 0.8
    pos_integral_gain_per_s: float = 3.0
    current_integral_gain_V_per_As: float = 0.0
    velocity_filter_hz: float = 400.0
    deflection_filter_hz: float = 0.0
    torque_feedforward_gain: float = 1.0
    velocity_feedforward_gain: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _INTEGER:
                if isinstance(value, bool) or not isinstance(value, int) or not 4 <= value <= 32:
                    raise PlantValueError(
                        f"{f.name}: expected an integer number of bits in 4..32, got {value!r}"
                    )
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise PlantValueError(f"{f.name}: expected a real number, got {value!r}")
            if not math.isfinite(value):
                raise PlantValueError(f"{f.name}: expected a finite number, got {value!r}")
            if f.name in _FRACTION:
                if not 0.0 < value <= 1.0:
                    raise PlantValueError(f"{f.name}: expected a value in (0, 1], got {value!r}")
            elif f.name in _NONNEGATIVE:
                if value < 0.0:
                    raise PlantValueError(f"{f.name}: expected a value >= 0, got {value!r}")
            elif f.name in ("ambient_C", "max_winding_C", "derate_start_C"):
                pass
            elif value <= 0.0:
                raise PlantValueError(f"{f.name}: expected a value > 0, got {value!r}")
        if self.winding_housing_resistance_K_per_W >= self.thermal_resistance_K_per_W:
            raise PlantValueError(
                "winding_housing_resistance_K_per_W: expected < thermal_resistance_K_per_W "
                f"({self.thermal_resistance_K_per_W}), "
                f"got {self.winding_housing_resistance_K_per_W!r}"
            )
        if self.peak_current_A < self.continuous_current_A:
            raise PlantValueError(
                f"peak_current_A: expected >= continuous_current_A ({self.continuous_current_A}),"
                f" got {self.peak_current_A!r}"
            )
        if not self.ambient_C < self.derate_start_C < self.max_winding_C:
            raise PlantValueError(
                "derate_start_C: expected ambient_C < derate_start_C < max_winding_C, got "
                f"{self.ambient_C!r} / {self.derate_start_C!r} / {self.max_winding_C!r}"
            )
        if self.range_deg >= 180.0:
            raise PlantValueError(f"range_deg: expected a value < 180, got {self.range_deg!r}")

    # Derived quantities (output-referred) -------------------------------------------------
    @property
    def reflected_inertia_kg_m2(self) -> float:
        """Rotor inertia seen at the gearbox output, ``J_m N^2`` (kg.m^2)."""
        return self.rotor_inertia_kg_m2 * self.gear_ratio**2

    @property
    def reflected_viscous_Nms_per_rad(self) -> float:
        """Motor viscous friction seen at the gearbox output, ``b_m N^2`` (N.m.s/rad)."""
        return self.motor_viscous_Nms_per_rad * self.gear_ratio**2

    @property
    def torque_gain_Nm_per_A(self) -> float:
        """Output torque per ampere with an ideal gearbox, ``k_t N`` (N.m/A)."""
        return self.torque_constant_Nm_per_A * self.gear_ratio

    @property
    def thermal_capacitance_J_per_K(self) -> float:
        """Winding heat capacity, ``tau_w / R_wh`` (J/K)."""
        return self.thermal_time_constant_s / self.winding_housing_resistance_K_per_W

    @property
    def housing_capacitance_J_per_K(self) -> float:
        """Housing heat capacity, ``tau_h / R_ha`` (J/K)."""
        r_ha = self.thermal_resistance_K_per_W - self.winding_housing_resistance_K_per_W
        return self.housing_time_constant_s / r_ha

    @property
    def no_load_speed_rad_per_s(self) -> float:
        """Output speed at which the back-EMF equals the bus voltage (rad/s)."""
        return self.bus_voltage_V / self.torque_gain_Nm_per_A
