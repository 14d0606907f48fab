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


def _system(tmp_path, c_mass_fmu, c_integrator_fmu, *, src_step="0.01",
            interpolation="linear", extra=""):
    """Write GROUP_SYSTEM (``extra``: more TOML after it) as tmp_path/system.toml."""
    path = tmp_path / "system.toml"
    path.write_text(
        GROUP_SYSTEM.replace("SRC_STEP", src_step).replace("INTERPOLATION", interpolation)
        .format(integrator=c_integrator_fmu.as_posix(), mass=c_mass_fmu.as_posix()) + extra,
        encoding="utf-8")
    return path


def _spec(tmp_path, faults, parameters=""):
    """A campaign spec on tmp_path/system.toml with ``faults`` (TOML inline tables)."""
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
    _system(tmp_path, c_mass_fmu, c_integrator_fmu, src_step=src_step)
    spec = _spec(tmp_path, [fault])
    out = tmp_path / "out"
    with pytest.raises(CosimValueError, match=r"scenario \w+ \(base, bias on .*" + match):
        run_campaign(spec, out, workers=1, processes=False, progress=False)
    assert not (out / "scenarios").exists()


def test_a_failure_in_initialization_mode_frees_every_instance_without_fmi2_terminate(
        tmp_path, c_mass_fmu, c_integrator_fmu, monkeypatch):
    # a NaN force into the group at t = 0: the mass refuses it in initialization mode. FMI
    # 2.0 allows no fmi2Terminate there (only fmi2FreeInstance); every instance, group
    # members included, had been terminated, each refusing it (hidden behind the run's error)
    from cosim import master

    path = _system(tmp_path, c_mass_fmu, c_integrator_fmu,
                   extra='[[faults]]\nsignal = "src.source"\nkind = "dropout"\n')
    closed, close = {}, master._Instance.close

    def recording_close(self):
        had_fmu = self.fmu is not None
        problems = close(self)
        closed[self.name] = (had_fmu, self.fmu, problems)
        return problems

    monkeypatch.setattr(master._Instance, "close", recording_close)
    with pytest.raises(master.CosimRuntimeError, match=r"component 'a': fmi2SetReal failed "
                                                       r"at t=0\.0 s"):
        master.run_system(path, None, progress=False)
    assert closed == {name: (True, None, []) for name in ("src", "a", "b")}
