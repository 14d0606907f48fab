"""The channel set the walker-based tests of the PIP model train on (6 of the 8 sensors)."""

CHANNELS = {
    "observed": ["shank_angle_deg", "shank_velocity_dps", "thigh_angle_deg",
                 "thigh_velocity_dps", "heel_pressure_mbar", "toe_pressure_mbar"],
    "latent": ["ankle_angle_deg"],
    "control": ["ankle_angle_deg"],
    "phase": ["shank_angle_deg", "shank_velocity_dps"],
}
