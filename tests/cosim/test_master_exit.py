"""A process that co-simulated an FMU calling scipy's LAPACK from a worker thread exits cleanly."""

import os
import subprocess
import sys
from pathlib import Path

SCRIPT = """
import sys, threading

def work():
    from cosim.master import run_system
    run_system(sys.argv[1], progress=False)

t = threading.Thread(target=work)
t.start()
t.join()
print("finished", flush=True)
"""


def test_an_fmu_that_loads_lapack_in_a_worker_thread_lets_the_process_exit(write_system,
                                                                            tmp_path):
    """The FMU's import of scipy.linalg would be the process's first (it loads scipy's
    libgfortran), and in a worker thread: without the master's own import first, the process
    aborted at exit with "free(): corrupted unsorted chunks" (exit status -6), every time."""
    system = write_system("""
[simulation]
step_size_s = 0.001
stop_time_s = 0.05

[components.lap]
fmu = "{lapack}"
""")
    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ, PYTHONPATH=str(root), OPENBLAS_NUM_THREADS="1")
    # A script file, not -c: the heap's layout decides whether glibc notices the damage, and
    # with -c it did not (measured).
    script = tmp_path / "run_in_thread.py"
    script.write_text(SCRIPT)
    proc = subprocess.run([sys.executable, str(script), str(system)], capture_output=True,
                          text=True, timeout=120, env=env, cwd=root)
    assert "finished" in proc.stdout, proc.stderr[-2000:]
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])
