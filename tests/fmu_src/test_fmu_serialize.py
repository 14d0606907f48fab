"""fmi2SerializeFMUstate: a state saved as bytes restores into another instance exactly, and
bytes that are not a state are refused with a logged error, not a crash."""

from __future__ import annotations

import numpy as np
import pytest
from fmu_harness import FmuInstance, input_rows

pytestmark = pytest.mark.fmu

STEP_S = 0.001
N_BEFORE, N_AFTER = 500, 700  # the gait source's 1 s chunk boundary falls after the save
START = {
    "GaitSource": {"speed_mps": 0.9, "subject_seed": 2, "precompute_s": 0.8},
    "PipController": {"lookahead_s": 0.03},
    "BaselineController": {"stride_duration_s": 1.1},
    "AnkleActuator": {"can_latency_s": 0.002, "can_jitter_s": 0.0005},
}


def _steps(inst: FmuInstance, inputs: np.ndarray, k0: int, k1: int) -> np.ndarray:
    in_vr = [inst.vr(n) for n in inst.names("input")]
    out_vr = [inst.vr(n) for n in inst.names("output") if inst.vars[n].type == "Real"]
    out = []
    for k in range(k0, k1):
        if in_vr:
            inst.fmu.setReal(in_vr, [float(v) for v in inputs[k]])
        inst.fmu.doStep(k * STEP_S, STEP_S)
        out.append(inst.fmu.getReal(out_vr))
    return np.array(out)


@pytest.mark.parametrize("name", sorted(START))
def test_a_serialized_state_restores_into_a_new_instance(built_fmus, name):
    fmu = built_fmus.fmus[name]
    first = FmuInstance(fmu, instance_name=f"saved_{name}")
    first.instantiate()
    first.initialize(START[name])
    inputs = input_rows(first.names("input"), N_BEFORE + N_AFTER, STEP_S)
    _steps(first, inputs, 0, N_BEFORE)
    state = first.fmu.getFMUstate()
    data = first.fmu.serializeFMUstate(state)
    first.fmu.freeFMUstate(state)
    expected = _steps(first, inputs, N_BEFORE, N_BEFORE + N_AFTER)
    first.close()
    assert data.startswith(b'{"format":"pipcosim-fmu-state/1"')

    second = FmuInstance(fmu, instance_name=f"restored_{name}")
    second.instantiate()
    second.initialize(START[name])
    restored = second.fmu.deSerializeFMUstate(data)
    second.fmu.setFMUstate(restored)
    second.fmu.freeFMUstate(restored)
    np.testing.assert_array_equal(_steps(second, inputs, N_BEFORE, N_BEFORE + N_AFTER),
                                  expected)
    assert not [m for status, m in second.messages if status >= 3], second.messages

    # Bytes that are not a state: logged at fmi2Error, and the instance refuses to step on.
    bad = second.fmu.deSerializeFMUstate(b'{"format":"pipcosim-fmu-state/1","state":[1]}'
                                         if name == "GaitSource" else b"not a state")
    second.fmu.setFMUstate(bad)
    second.fmu.freeFMUstate(bad)
    errors = [m for status, m in second.messages if status == 3]
    assert any("could not be restored" in m for m in errors), second.messages
    with pytest.raises(Exception, match="discard"):
        second.fmu.doStep(0.0, STEP_S)
    second.close()
