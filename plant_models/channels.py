"""Standard channel names of the gait source (units in the names; the paper's units)."""

OBSERVED_CHANNELS: tuple[str, ...] = (
    "shank_angle_deg",
    "shank_velocity_dps",
    "thigh_angle_deg",
    "thigh_velocity_dps",
    "heel_pressure_mbar",
    "meta1_pressure_mbar",
    "meta4_pressure_mbar",
    "toe_pressure_mbar",
)
"""The 8 sensor channels: shank and thigh IMUs, four insole air bladders."""

LATENT_CHANNELS: tuple[str, ...] = (
    "ankle_angle_deg",
    "ankle_moment_Nmm_per_kg",
    "ankle_force_N_per_kg",
    "knee_angle_deg",
    "knee_moment_Nmm_per_kg",
    "knee_force_N_per_kg",
)
"""The 6 ground-truth biomechanical channels."""

CONTROL_CHANNELS: tuple[str, ...] = ("ankle_angle_deg",)
"""The latent channel that becomes the prosthesis command."""

PHASE_CHANNELS: tuple[str, ...] = ("shank_angle_deg", "shank_velocity_dps")
"""The angle / angular-velocity pair that drives the phase lookup."""
