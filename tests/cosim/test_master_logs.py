"""The FMU log messages of each run, through fmpy's one process-wide printf proxy."""

import ctypes
import gc

from cosim.master import _Logs


def _address(fn) -> int:
    return ctypes.cast(fn, ctypes.c_void_p).value


def test_each_run_keeps_its_own_fmu_messages():
    a, b = _Logs(), _Logs()
    # Both structs now call fmpy's C proxy, which forwards to one logger of the process.
    assert _address(a.callbacks.logger) == _address(b.callbacks.logger)
    log = a.callbacks.logger
    log(a.key, b"controller", 3, b"logAll", b"from run a")
    log(b.key, b"controller", 1, b"logAll", b"from run b")
    assert a.last("controller") == ["[error] from run a"]
    assert b.last("controller") == ["[warning] from run b"]
    # The later run over and its objects collected: the earlier run's FMUs still log, into
    # their own run (the proxy's logger is not the later run's, now freed, callback).
    del b
    gc.collect()
    log(a.key, b"controller", 0, b"logAll", b"still here")
    assert a.last("controller")[-1] == "[ok] still here"
    log(10**9, b"controller", 0, b"logAll", b"a run that is over")  # dropped, no error
    assert len(a.last("controller")) == 2
