"""Session-wide test settings: headless plots, single-threaded BLAS (see pip_model.threads)."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
