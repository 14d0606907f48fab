"""FMI 3.0 co-simulation FMUs, driven by the master through the FMI 2.0 calls it makes.

:class:`Fmi3Slave` wraps fmpy's ``FMU3Slave`` so that it answers the calls the master makes
of an ``fmpy.fmi2.FMU2Slave`` (the same names and raw signatures), and the stepping loops,
the initialization and the clean-up run FMI 3.0 FMUs unchanged:

==============================  ==============================================================
what the master calls           what the FMI 3.0 FMU gets
==============================  ==============================================================
``fmi2GetReal`` / ``SetReal``   ``fmi3GetFloat64`` / ``fmi3SetFloat64`` (scalars: nValues = n)
``fmi2GetInteger`` / ...        ``fmi3GetInt32`` / ``fmi3SetInt32``
``fmi2GetBoolean`` / ...        ``fmi3GetBoolean`` / ``fmi3SetBoolean`` (C ``bool``, converted
                                from and to the master's ``int`` arrays)
``setupExperiment``             kept for ``fmi3EnterInitializationMode(startTime, stopTime)``
``fmi2DoStep``                  ``fmi3DoStep``; ``terminateSimulation`` (with fmi3OK, fmi3Warning
                                or fmi3Discard) becomes fmi2Discard with fmi2Terminated true
                                and the FMU's ``lastSuccessfulTime``, which the master ends the
                                run at (as for an FMI 2.0 FMU); an ``earlyReturn``, which the
                                FMU was not allowed, fails the step (:attr:`step_problem`)
==============================  ==============================================================

Only scalar ``Float64``, ``Int32``, ``Boolean`` and ``String`` variables can be connected,
recorded or given values (:data:`SUPPORTED_TYPES`); other types and arrays are named when a
system uses them. The FMU is instantiated without event mode and without early return.
"""

from __future__ import annotations

import ctypes
import re
from collections.abc import Callable, Mapping, Sequence
from typing import Any

SUPPORTED_TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean",
                   "String": "String"}
"""FMI 3.0 variable types the master handles, and the FMI 2.0 type each is handled as."""
FMI2_DISCARD = 2
FMI2_ERROR = 3
FUNCTION_NAMES = {
    "fmi2Instantiate": "fmi3InstantiateCoSimulation",
    "fmi2SetupExperiment": "fmi3EnterInitializationMode",
    "fmi2EnterInitializationMode": "fmi3EnterInitializationMode",
    "fmi2ExitInitializationMode": "fmi3ExitInitializationMode",
    "fmi2DoStep": "fmi3DoStep",
    "fmi2GetReal": "fmi3GetFloat64", "fmi2SetReal": "fmi3SetFloat64",
    "fmi2GetInteger": "fmi3GetInt32", "fmi2SetInteger": "fmi3SetInt32",
    "fmi2GetBoolean": "fmi3GetBoolean", "fmi2SetBoolean": "fmi3SetBoolean",
    "fmi2GetString": "fmi3GetString", "fmi2SetString": "fmi3SetString",
    "fmi2Terminate": "fmi3Terminate", "fmi2FreeInstance": "fmi3FreeInstance",
    # model exchange (cosim.fmi3_model.Fmi3Model)
    "fmi2SetTime": "fmi3SetTime", "fmi2SetContinuousStates": "fmi3SetContinuousStates",
    "fmi2GetContinuousStates": "fmi3GetContinuousStates",
    "fmi2GetDerivatives": "fmi3GetContinuousStateDerivatives",
    "fmi2GetEventIndicators": "fmi3GetEventIndicators",
    "fmi2GetNominalsOfContinuousStates": "fmi3GetNominalsOfContinuousStates",
    "fmi2EnterEventMode": "fmi3EnterEventMode", "fmi2NewDiscreteStates": "fmi3UpdateDiscreteStates",
    "fmi2EnterContinuousTimeMode": "fmi3EnterContinuousTimeMode",
    "fmi2CompletedIntegratorStep": "fmi3CompletedIntegratorStep",
}
"""The FMI 3.0 function behind each FMI 2.0 call of the master (errors name the one called)."""
STATUS_NAMES = {f"fmi2{s}": f"fmi3{s}" for s in ("OK", "Warning", "Discard", "Error", "Fatal")}
_FMI2_NAME = re.compile(r"\bfmi2[A-Z]\w*")


def _fmi3_name(name: str, model_exchange: bool) -> str:
    """The FMI 3.0 function or status for an FMI 2.0 one (others unchanged)."""
    if model_exchange and name == "fmi2Instantiate":
        return "fmi3InstantiateModelExchange"
    return FUNCTION_NAMES.get(name) or STATUS_NAMES.get(name, name)


def fmi3_function_name(text: str, model_exchange: bool = False) -> str:
    """``text`` (a function name, maybe followed by more) with an FMI 2.0 function name at
    its start replaced by the FMI 3.0 function :class:`Fmi3Slave` (or, ``model_exchange``,
    :class:`cosim.fmi3_model.Fmi3Model`) calls for it."""
    head, sep, rest = text.partition(" ")
    return _fmi3_name(head, model_exchange) + sep + rest


def fmi3_names(text: str, model_exchange: bool = False) -> str:
    """``text`` with every FMI 2.0 function and status name in it replaced by the FMI 3.0
    one (as :func:`fmi3_function_name`): the details of an error, which the version-blind
    stepping code writes in FMI 2.0's names."""
    return _FMI2_NAME.sub(lambda m: _fmi3_name(m.group(0), model_exchange), text)


class Fmi3Instance:
    """An FMI 3.0 FMU behind the FMI 2.0-shaped calls of the master: the lifecycle and the
    values, which both interfaces share (:class:`Fmi3Slave`, and
    :class:`cosim.fmi3_model.Fmi3Model` for model exchange).

    Parameters
    ----------
    guid : str
        The ``instantiationToken``.
    unzipDirectory : str
    modelIdentifier : str
    instanceName : str
    log : callable
        ``log(instance_name: bytes, status: int, message: bytes)``: where the FMU's log
        messages go (the master's ``_Logs.add``).
    fmu_class : type
        fmpy's ``FMU3Slave`` or ``FMU3Model``.
    """

    def __init__(self, guid: str, unzipDirectory: str, modelIdentifier: str,
                 instanceName: str, log: Callable[[bytes, int, bytes], None],
                 fmu_class: type) -> None:
        self._fmu = fmu_class(guid=guid, unzipDirectory=unzipDirectory,
                              modelIdentifier=modelIdentifier, instanceName=instanceName)
        self._name = instanceName.encode("utf-8")
        self._log = log
        self._start_s = 0.0
        self._stop_s: float | None = None
        self.terminated = False
        self.last_successful_time_s: float | None = None
        self.step_problem: str | None = None
        """Why a doStep that the FMU returned as fmi3OK or fmi3Warning failed (then the
        step function returns fmi2Error), else None."""
        self._functions: dict[str, Callable[..., int]] = {}

    @property
    def component(self) -> Any:
        """The FMI 3.0 instance (``fmi3Instance``)."""
        return self._fmu.component

    # lifecycle -------------------------------------------------------------------------
    def instantiate(self, callbacks: Any = None, loggingOn: bool = True) -> None:
        """``fmi3InstantiateCoSimulation`` or ``fmi3InstantiateModelExchange``
        (``callbacks``, FMI 2.0's, are not used: the log goes to ``log``)."""
        def log_message(_env, status, _category, message):
            self._log(self._name, status, message)

        self._fmu.instantiate(loggingOn=loggingOn, logMessage=log_message)
        raw = self._fmu._functions
        self._functions = {
            "fmi2GetReal": _scalars(raw["fmi3GetFloat64"]),
            "fmi2SetReal": _scalars(raw["fmi3SetFloat64"]),
            "fmi2GetInteger": _scalars(raw["fmi3GetInt32"]),
            "fmi2SetInteger": _scalars(raw["fmi3SetInt32"]),
            "fmi2GetBoolean": _booleans(raw["fmi3GetBoolean"], "get"),
            "fmi2SetBoolean": _booleans(raw["fmi3SetBoolean"], "set"),
            **self._interface_functions(raw),
        }

    def _interface_functions(self, raw: Mapping[str, Any]) -> dict[str, Callable[..., int]]:
        """The interface's own calls, by the FMI 2.0 names the master uses."""
        return {}

    def setupExperiment(self, startTime: float = 0.0, stopTime: float | None = None,
                        **_: Any) -> None:
        """FMI 3.0 has no such call: the times go to :meth:`enterInitializationMode`."""
        self._start_s, self._stop_s = float(startTime), stopTime

    def enterInitializationMode(self) -> None:
        self._fmu.enterInitializationMode(startTime=self._start_s, stopTime=self._stop_s)

    def exitInitializationMode(self) -> None:
        self._fmu.exitInitializationMode()

    def terminate(self) -> None:
        self._fmu.terminate()

    def freeInstance(self) -> None:
        self._fmu.freeInstance()

    def freeLibrary(self) -> None:
        self._fmu.freeLibrary()

    # values ----------------------------------------------------------------------------
    def setReal(self, vr: Sequence[int], value: Sequence[float]) -> None:
        self._fmu.setFloat64(vr, value)

    def setInteger(self, vr: Sequence[int], value: Sequence[int]) -> None:
        self._fmu.setInt32(vr, value)

    def setBoolean(self, vr: Sequence[int], value: Sequence[bool]) -> None:
        self._fmu.setBoolean(vr, value)

    def setString(self, vr: Sequence[int], value: Sequence[str]) -> None:
        self._fmu.setString(vr, value)


class Fmi3Slave(Fmi3Instance):
    """An FMI 3.0 co-simulation FMU behind the FMI 2.0-shaped calls of the master
    (parameters as :class:`Fmi3Instance`, without ``fmu_class``)."""

    def __init__(self, guid: str, unzipDirectory: str, modelIdentifier: str,
                 instanceName: str, log: Callable[[bytes, int, bytes], None]) -> None:
        from fmpy.fmi3 import FMU3Slave

        super().__init__(guid, unzipDirectory, modelIdentifier, instanceName, log, FMU3Slave)

    def _interface_functions(self, raw: Mapping[str, Any]) -> dict[str, Callable[..., int]]:
        return {"fmi2DoStep": self._do_step_function(raw["fmi3DoStep"])}

    # the status of a step ---------------------------------------------------------------
    def getBooleanStatus(self, kind: int) -> bool:
        """fmi2Terminated: whether the last doStep returned ``terminateSimulation``."""
        from fmpy.fmi2 import fmi2Terminated

        if kind != fmi2Terminated:
            raise ValueError(f"status kind {kind} has no FMI 3.0 counterpart")
        return self.terminated

    def getRealStatus(self, kind: int) -> float | None:
        """fmi2LastSuccessfulTime: the ``lastSuccessfulTime`` of the last doStep."""
        from fmpy.fmi2 import fmi2LastSuccessfulTime

        if kind != fmi2LastSuccessfulTime:
            raise ValueError(f"status kind {kind} has no FMI 3.0 counterpart")
        return self.last_successful_time_s

    def _do_step_function(self, raw: Any) -> Callable[[Any, float, float, int], int]:
        event, terminate, early = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool()
        last = ctypes.c_double()
        refs = tuple(ctypes.byref(x) for x in (event, terminate, early, last))

        def do_step(c: Any, t_s: float, h_s: float, no_prior: int) -> int:
            status = raw(c, t_s, h_s, bool(no_prior), *refs)
            # fmi3Discard with terminateSimulation: the FMU got to lastSuccessfulTime and
            # asks to end there (FMI 2.0's fmi2Discard with fmi2Terminated), not a failure
            if status <= FMI2_DISCARD and terminate.value:
                self.terminated = True
                self.last_successful_time_s = last.value
                return FMI2_DISCARD  # the master's sign of an FMU ending the simulation
            if status <= 1 and early.value:
                # instantiated with earlyReturnAllowed false, so a non-conforming FMU: it
                # reached only lastSuccessfulTime, and going on from t + h is silently wrong
                self.step_problem = (f"it returned early, at lastSuccessfulTime {last.value!r} "
                                     f"s, although instantiated with earlyReturnAllowed false")
                return FMI2_ERROR
            return status

        return do_step


def _scalars(raw: Any) -> Callable[[Any, Any, int, Any], int]:
    """An FMI 3.0 getter or setter of scalars with FMI 2.0's arguments (nValues = n)."""
    return lambda c, vrs, n, vals: raw(c, vrs, n, vals, n)


def _booleans(raw: Any, direction: str) -> Callable[[Any, Any, int, Any], int]:
    """An FMI 3.0 Boolean getter or setter (``direction`` "get" / "set") with FMI 2.0's
    arguments: the master's ``int`` values copied through a C ``bool`` buffer. ``vals`` is an
    ``int`` array or a reference to one ``int`` (``ctypes.byref``, as a group's links pass
    their values)."""
    buffers: dict[int, Any] = {}
    int_pointer = ctypes.POINTER(ctypes.c_int)

    def call(c: Any, vrs: Any, n: int, vals: Any) -> int:
        buf = buffers.get(n)
        if buf is None:
            buf = buffers[n] = (ctypes.c_bool * n)()
        vals = ctypes.cast(vals, int_pointer)  # a reference cannot be indexed, a pointer can
        if direction == "set":
            for i in range(n):
                buf[i] = bool(vals[i])
            return raw(c, vrs, n, buf, n)
        status = raw(c, vrs, n, buf, n)
        for i in range(n):
            vals[i] = buf[i]
        return status

    return call
