"""The new features (groups, interpolated inputs, FMI 3.0 model exchange) through the
project's other entry points: campaigns, SSP archives, fault injection and the CLI.

The system: a co-simulation source (the C integrator FMU's polynomial output) pushes mass
``a`` of a two-mass chain integrated as one group (``tests/cosim/c_fmus/cosimtest_mass.c``);
``a`` may take the force as a line over each step.
"""

from __future__ import annotations

import pytest

from cosim.campaign import run_campaign
from cosim.errors import CosimValueError

pytestmark = pytest.mark.fmu

GROUP_SYSTEM = """
[simulation]
step_size_s = 0.01
stop_time_s = 0.2
[components.src]
fmu = "{integrator}"
step_size_s = SRC_STEP
start = {{ offset = 1.0, slope_per_s = 2.0 }}
[components.a]
fmu = "{mass}"
start = {{ x0_m = 0.1, k_coupling_N_per_m = 2000.0 }}
input_interpolation = "INTERPOLATION"
[components.b]
fmu = "{mass}"
start = {{ m_kg = 0.5, k_coupling_N_per_m = 2000.0 }}
[groups.chain]
components = ["a", "b"]
relative_tolerance = 1e-8
[[connections]]
from = "a.x_m"
to = "b.x_other_m"
[[connections]]
from = "b.x_m"
to = "a.x_other_m"
[[connections]]
from = "src.source"
to = "a.force_in_N"
[record]
signals = ["a.x_m", "b.x_m", "src.source"]
[metrics.gap]
kind = "tracking"
actual = "b.x_m"
reference = "a.x_m"
"""


def _write(tmp_path, c_mass_fmu, c_integrator_fmu, faults, *, src_step="0.01",
           interpolation="linear", parameters=""):
    """The system file and a campaign spec with ``faults`` (TOML inline tables) on it."""
    (tmp_path / "system.toml").write_text(
        GROUP_SYSTEM.replace("SRC_STEP", src_step).replace("INTERPOLATION", interpolation)
        .format(integrator=c_integrator_fmu.as_posix(), mass=c_mass_fmu.as_posix()),
        encoding="utf-8")
    spec = tmp_path / "campaign.toml"
    spec.write_text('system = "system.toml"\n[grid]\n'
                    f'faults = [ {", ".join(faults)} ]\n'
                    + (f"[grid.parameters]\n{parameters}\n" if parameters else ""),
                    encoding="utf-8")
    return spec


@pytest.mark.parametrize("fault,src_step,match", [
    # a fault on a connection inside a group: the run refuses it
    ('{ signal = "a.x_m", kind = "bias", offset = 0.01, start_s = 0.1 }', "0.01",
     r"connection a.x_m -> b.x_other_m inside the group carries a fault"),
    # a fault on a line from a coarser source: the run refuses it
    ('{ signal = "src.source", kind = "bias", offset = 1.0, start_s = 0.1 }', "0.02",
     r"components.a.input_interpolation: connection src.source -> a.force_in_N carries a "
     r"fault"),
])
def test_a_campaign_refuses_faults_the_run_refuses_before_any_scenario_runs(
        tmp_path, c_mass_fmu, c_integrator_fmu, fault, src_step, match):
    # each fault scenario had run and been recorded as an error, the campaign going on
    spec = _write(tmp_path, c_mass_fmu, c_integrator_fmu, [fault], src_step=src_step)
    out = tmp_path / "out"
    with pytest.raises(CosimValueError, match=r"scenario \w+ \(base, bias on .*" + match):
        run_campaign(spec, out, workers=1, processes=False, progress=False)
    assert not (out / "scenarios").exists()
