"""FMI 3.0 model-exchange FMUs, integrated by the master through the FMI 2.0 calls it makes.

:class:`Fmi3Model` wraps fmpy's ``FMU3Model`` so that :class:`cosim.model_exchange.
ModelExchangeStepper` (alone or in a group) and the master drive it as they drive an
``fmpy.fmi2.FMU2Model``: the same names and raw signatures in ``_functions``. Besides the
values and the lifecycle of :class:`cosim.fmi3_slave.Fmi3Instance`:

=====================================  =========================================================
what the stepper calls                 what the FMI 3.0 FMU gets
=====================================  =========================================================
``fmi2SetTime``, ``fmi2SetContinuous   ``fmi3SetTime``, ``fmi3SetContinuousStates``, ...
States``, ``fmi2GetContinuousStates``  (the same arguments)
``fmi2GetDerivatives``                 ``fmi3GetContinuousStateDerivatives``
``fmi2GetEventIndicators``,            ``fmi3GetEventIndicators``,
``fmi2GetNominalsOfContinuousStates``  ``fmi3GetNominalsOfContinuousStates``
``fmi2EnterEventMode``,                ``fmi3EnterEventMode``, ``fmi3EnterContinuousTimeMode``
``fmi2EnterContinuousTimeMode``
``fmi2NewDiscreteStates(c, &info)``    ``fmi3UpdateDiscreteStates`` with its six results
                                       written into the ``fmi2EventInfo``
``fmi2CompletedIntegratorStep``        ``fmi3CompletedIntegratorStep``, its C ``bool`` results
                                       copied into the caller's ``int`` flags
=====================================  =========================================================

FMI 3.0's clocks, arrays and types other than Float64, Int32, Boolean and String are not
handled (:data:`cosim.fmi3_slave.SUPPORTED_TYPES`).
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Mapping
from typing import Any

from cosim.fmi3_slave import Fmi3Instance


class Fmi3Model(Fmi3Instance):
    """An FMI 3.0 model-exchange FMU behind the FMI 2.0-shaped calls of the master
    (parameters as :class:`cosim.fmi3_slave.Fmi3Instance`, without ``fmu_class``)."""

    def __init__(self, guid: str, unzipDirectory: str, modelIdentifier: str,
                 instanceName: str, log: Callable[[bytes, int, bytes], None]) -> None:
        from fmpy.fmi3 import FMU3Model

        super().__init__(guid, unzipDirectory, modelIdentifier, instanceName, log, FMU3Model)

    def enterInitializationMode(self) -> None:
        # no tolerance given: the master's integrator, not the FMU, keeps to one
        self._fmu.enterInitializationMode(startTime=self._start_s, stopTime=self._stop_s)

    def _interface_functions(self, raw: Mapping[str, Any]) -> dict[str, Callable[..., int]]:
        same = {"fmi2SetTime": "fmi3SetTime",
                "fmi2SetContinuousStates": "fmi3SetContinuousStates",
                "fmi2GetContinuousStates": "fmi3GetContinuousStates",
                "fmi2GetDerivatives": "fmi3GetContinuousStateDerivatives",
                "fmi2GetEventIndicators": "fmi3GetEventIndicators",
                "fmi2GetNominalsOfContinuousStates": "fmi3GetNominalsOfContinuousStates",
                "fmi2EnterEventMode": "fmi3EnterEventMode",
                "fmi2EnterContinuousTimeMode": "fmi3EnterContinuousTimeMode"}
        return {**{fmi2: raw[fmi3] for fmi2, fmi3 in same.items()},
                "fmi2NewDiscreteStates": _update_discrete_states(
                    raw["fmi3UpdateDiscreteStates"]),
                "fmi2CompletedIntegratorStep": _completed_integrator_step(
                    raw["fmi3CompletedIntegratorStep"])}


def _update_discrete_states(raw: Any) -> Callable[[Any, Any], int]:
    """``fmi2NewDiscreteStates(c, byref(fmi2EventInfo))`` by ``fmi3UpdateDiscreteStates``."""
    flags = [ctypes.c_bool() for _ in range(5)]
    next_time = ctypes.c_double()
    refs = [ctypes.byref(f) for f in flags] + [ctypes.byref(next_time)]

    def call(c: Any, info_ref: Any) -> int:
        status = raw(c, *refs)
        info = info_ref._obj  # the fmi2EventInfo the reference points to
        (info.newDiscreteStatesNeeded, info.terminateSimulation,
         info.nominalsOfContinuousStatesChanged, info.valuesOfContinuousStatesChanged,
         info.nextEventTimeDefined) = (int(f.value) for f in flags)
        info.nextEventTime = next_time.value
        return status

    return call


def _completed_integrator_step(raw: Any) -> Callable[[Any, int, Any, Any], int]:
    """``fmi2CompletedIntegratorStep(c, noSetPrior, byref(enter), byref(terminate))`` by
    ``fmi3CompletedIntegratorStep``, whose flags are C ``bool``."""
    enter, terminate = ctypes.c_bool(), ctypes.c_bool()
    refs = (ctypes.byref(enter), ctypes.byref(terminate))

    def call(c: Any, no_set_prior: int, enter_ref: Any, terminate_ref: Any) -> int:
        status = raw(c, bool(no_set_prior), *refs)
        enter_ref._obj.value = int(enter.value)
        terminate_ref._obj.value = int(terminate.value)
        return status

    return call
