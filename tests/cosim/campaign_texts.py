"""System and campaign texts shared by the campaign tests (``{source}`` / ``{delay}`` are the
test FMUs' paths, filled in by the ``write_system`` fixture)."""

SOURCE_DELAY_SYSTEM = """
[simulation]
step_size_s = 0.01
stop_time_s = 1.0
[components.src]
fmu = "{source}"
start = { amplitude = 2.0, step_time_s = 0.0, ramp_per_s = 1.0 }
[components.dly]
fmu = "{delay}"
[[connections]]
from = "src.y"
to = "dly.u"
[record]
signals = ["src.y", "dly.y"]
[metrics.tracking]
kind = "tracking"
actual = "dly.y"
reference = "src.y"
start_s = 0.1
"""
"""A step source into a delay, tracking the delay's output against the source's."""

BIAS_SPEC = """
system = "system.toml"
stop_time_s = 0.5
[grid]
severities = [1.0, 2.0]
faults = [ { signal = "src.y", kind = "bias", offset = 0.5, start_s = 0.2 } ]
[grid.parameters]
"src.amplitude" = [1.0, AMPLITUDE]
"""
"""Six scenarios on ``SOURCE_DELAY_SYSTEM``: nominal and a bias at two severities, for two
amplitudes (``AMPLITUDE`` is the second one's text)."""
