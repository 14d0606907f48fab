"""Test helper: run one FMI 2.0 co-simulation FMU through fmpy, capturing its log messages."""

from __future__ import annotations

import importlib.util
from ctypes import byref
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)


def upstream_missing(module: str) -> str | None:
    """Reason to skip when an upstream module has not landed yet, else None."""
    try:
        found = importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        found = False
    return None if found else f"upstream module {module} not available yet"


class FmuInstance:
    """One instantiated FMU with name-based access and captured log messages.

    Parameters
    ----------
    fmu_path : Path
        The ``.fmu`` file.
    instance_name : str
        FMI instance name.
    unzip_dir : Path, optional
        Where to extract the FMU (default: a fresh temporary folder).
    """

    def __init__(self, fmu_path: Path, instance_name: str = "inst",
                 unzip_dir: Path | None = None) -> None:
        from fmpy import calloc, free
        from fmpy.logging import addLoggerProxy

        self.md = read_model_description(str(fmu_path))
        self.unzip_dir = extract(str(fmu_path), None if unzip_dir is None else str(unzip_dir))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []

        def logger(_env, _name, status, _category, message):
            self.messages.append((int(status), message.decode("utf-8", "replace")))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(cb))
        self._callbacks = cb
        self._logger = logger
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.unzip_dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )

    def instantiate(self) -> None:
        """Instantiate (raises when the FMU refuses; messages stay in ``self.messages``)."""
        self.fmu.instantiate(loggingOn=True, callbacks=self._callbacks)

    def initialize(self, start: dict[str, float] | None = None) -> None:
        """Set up, set start values and leave initialization mode."""
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in (start or {}).items():
            self.set(name, value)
        self.fmu.exitInitializationMode()

    def vr(self, name: str) -> int:
        """Value reference of a variable."""
        return self.vars[name].valueReference

    def set(self, name: str, value: float) -> None:
        """Set a Real, Integer or Boolean variable by name."""
        v = self.vars[name]
        if v.type == "Real":
            self.fmu.setReal([v.valueReference], [float(value)])
        elif v.type == "Integer":
            self.fmu.setInteger([v.valueReference], [int(value)])
        else:
            self.fmu.setBoolean([v.valueReference], [bool(value)])

    def get(self, name: str) -> float:
        """Get a Real, Integer or Boolean variable by name."""
        v = self.vars[name]
        if v.type == "Real":
            return self.fmu.getReal([v.valueReference])[0]
        if v.type == "Integer":
            return self.fmu.getInteger([v.valueReference])[0]
        return self.fmu.getBoolean([v.valueReference])[0]

    def names(self, causality: str) -> list[str]:
        """Names of the variables with a causality, in model-description order."""
        return [v.name for v in self.md.modelVariables if v.causality == causality]

    def close(self) -> None:
        """Terminate (if possible) and free the instance."""
        try:
            self.fmu.terminate()
        except Exception:  # noqa: BLE001 - a failed instance may refuse to terminate
            pass
        # fmi2FreeInstance only: fmpy's freeInstance() also dlcloses the library, and
        # unloading a pythonfmu binary while the interpreter lives on is not safe.
        self.fmu.fmi2FreeInstance(self.fmu.component)


def run_controller(fmu_path: Path, inputs, step_s: float = 0.001,
                   start: dict[str, float] | None = None, outputs: list[str] | None = None):
    """Run a controller FMU over rows of inputs; return (output names, (n, n_out) array).

    Parameters
    ----------
    fmu_path : Path
    inputs : ndarray, shape (n_steps, n_inputs)
        Input values in the FMU's input order, one row per communication step.
    step_s : float
        Communication step (s).
    start : dict, optional
        Parameter start values.
    outputs : list of str, optional
        Output names to record (default all Real and Integer outputs).
    """
    import numpy as np

    inst = FmuInstance(fmu_path)
    inst.instantiate()
    inst.initialize(start)
    in_vr = [inst.vr(n) for n in inst.names("input")]
    names = outputs or inst.names("output")
    real = [n for n in names if inst.vars[n].type == "Real"]
    ints = [n for n in names if inst.vars[n].type == "Integer"]
    rvr = [inst.vr(n) for n in real]
    ivr = [inst.vr(n) for n in ints]
    out = np.empty((len(inputs), len(real) + len(ints)))
    fmu = inst.fmu
    for k, row in enumerate(inputs):
        fmu.setReal(in_vr, [float(v) for v in row])
        fmu.doStep(k * step_s, step_s)
        out[k, : len(real)] = fmu.getReal(rvr)
        if ivr:
            out[k, len(real):] = fmu.getInteger(ivr)
    inst.close()
    return real + ints, out


def assert_refused(inst: FmuInstance, expected: str) -> None:
    """Check an instance whose initialization failed: message logged, doStep refused.

    pythonfmu 0.7 cannot return fmi2Error from exitInitializationMode (a Python exception
    becomes fmi2Fatal and a later fmi2FreeInstance double-frees), so our FMUs log the problem
    at fmi2Error status and answer every doStep with fmi2Discard.
    """
    errors = [m for status, m in inst.messages if status == 3]  # fmi2Error
    assert any(expected in m for m in errors), inst.messages
    try:
        inst.fmu.doStep(0.0, 0.001)
    except Exception as exc:  # noqa: BLE001 - fmpy raises FMICallException
        assert "discard" in str(exc), exc
    else:
        raise AssertionError("doStep after a failed initialization was not refused")
    inst.close()


def input_rows(names: list[str], n_steps: int, step_s: float):
    """Plausible values for an FMU's inputs, shape (n_steps, len(names)): the sensors from a
    synthetic walk, sine waves for the actuator's command (deg) and load torque (N.m)."""
    import numpy as np
    from fmu_synthetic_gait import synthetic_recording

    rec = synthetic_recording(seed=5, duration_s=n_steps * step_s, sample_period_s=step_s)
    t = np.arange(n_steps) * step_s
    columns = []
    for name in names:
        if name in rec.channel_names:
            columns.append(rec.data[:n_steps, rec.channel_names.index(name)])
        elif name == "ankle_angle_cmd_deg":
            columns.append(10.0 * np.sin(2 * np.pi * t))
        elif name == "load_torque_Nm":
            columns.append(20.0 * np.sin(2 * np.pi * t))
        else:
            raise ValueError(f"input_rows: no values for input {name!r}")
    return np.column_stack(columns) if columns else np.empty((n_steps, 0))
