"""Single-threaded BLAS for learning runs.

The learners do many small matrix operations (25 x 25 eigendecompositions in
CMA-ES, 40 x 30 solves in the least-squares learners). On a loaded 2-core
machine OpenBLAS's worker threads spin and make each of them up to 300x slower
(measured: ``eigh`` 25 x 25 went from 0.09 ms to 29 ms). One thread is faster.
"""

from __future__ import annotations

import ctypes
import glob
import os

_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def single_thread_env() -> None:
    """Set the BLAS thread variables to 1 for child processes started after this call."""
    for name in _ENV:
        os.environ[name] = "1"


def limit_blas_threads(n: int = 1) -> bool:
    """Limit the already-loaded OpenBLAS of numpy to ``n`` threads; False if it cannot be found."""
    import numpy

    libs = glob.glob(os.path.join(os.path.dirname(numpy.__file__), os.pardir, "numpy.libs", "*openblas*"))
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for symbol in ("scipy_openblas_set_num_threads64_", "openblas_set_num_threads64_",
                       "openblas_set_num_threads"):
            fn = getattr(lib, symbol, None)
            if fn is not None:
                fn(ctypes.c_int(n))
                return True
    return False
