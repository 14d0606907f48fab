"""Keep BLAS single-threaded for the online filter's small matrices.

Measured here: a ProMP conditioning step took 8.2 ms with OpenBLAS on 2 threads and 0.67 ms on
one, when the two cores are shared with other work; the per-sample filter's matrices are far too
small to gain from threads. Hosts (CLI, tests, FMUs) call :func:`limit_blas_threads` once.
"""

from __future__ import annotations

import os

_limited = None


def limit_blas_threads(n_threads: int = 1) -> None:
    """Limit BLAS threads of this process (idempotent; a no-op if the user set them)."""
    global _limited
    if _limited is not None:
        return
    if "OPENBLAS_NUM_THREADS" in os.environ or "OMP_NUM_THREADS" in os.environ:
        _limited = False
        return
    from threadpoolctl import threadpool_limits

    _limited = threadpool_limits(limits=n_threads, user_api="blas")
