"""fmi2Reset: a tool re-running an instance (a parameter sweep, a second simulation) gets a
fresh one, with the same outputs as the first run, also after a refused initialization."""

from __future__ import annotations

import numpy as np
import pytest
from fmu_harness import FmuInstance, input_rows

pytestmark = pytest.mark.fmu

N_STEPS = 400
STEP_S = 0.001

# Per FMU: non-default parameters set at each initialization, and an invalid one.
CASES = {
    "GaitSource": ({"speed_mps": 0.8, "subject_seed": 3}, {"speed_mps": -1.0}),
    "PipController": ({"lookahead_s": 0.03}, {"lookahead_s": -1.0}),
    "BaselineController": ({"stride_duration_s": 1.2}, {"stride_duration_s": -1.0}),
    "AnkleActuator": ({"can_latency_s": 0.002}, {"can_latency_s": -1.0}),
}


def _run(inst: FmuInstance, start: dict, inputs: np.ndarray) -> np.ndarray:
    inst.initialize(start)
    in_vr = [inst.vr(n) for n in inst.names("input")]
    out_vr = [inst.vr(n) for n in inst.names("output") if inst.vars[n].type == "Real"]
    out = np.empty((N_STEPS, len(out_vr)))
    for k in range(N_STEPS):
        if in_vr:
            inst.fmu.setReal(in_vr, [float(v) for v in inputs[k]])
        inst.fmu.doStep(k * STEP_S, STEP_S)
        out[k] = inst.fmu.getReal(out_vr)
    inst.fmu.terminate()
    return out


@pytest.mark.parametrize("name", sorted(CASES))
def test_reset_gives_a_fresh_instance(built_fmus, name):
    good, bad = CASES[name]
    inst = FmuInstance(built_fmus.fmus[name], instance_name=f"reset_{name}")
    inst.instantiate()
    inputs = input_rows(inst.names("input"), N_STEPS, STEP_S)
    first = _run(inst, good, inputs)
    assert np.all(np.isfinite(first))

    inst.fmu.reset()
    second = _run(inst, good, inputs)
    np.testing.assert_array_equal(second, first)

    # A refused initialization, then reset and valid parameters: the instance works again.
    inst.fmu.reset()
    inst.initialize(bad)
    assert any(status == 3 for status, _ in inst.messages), inst.messages
    with pytest.raises(Exception, match="discard"):
        inst.fmu.doStep(0.0, STEP_S)
    inst.fmu.reset()
    third = _run(inst, good, inputs)
    np.testing.assert_array_equal(third, first)
    inst.fmu.fmi2FreeInstance(inst.fmu.component)
