"""One BLAS thread for the small linear algebra of fits, syntheses and batch workers.

The matrices here are small; a multi-threaded BLAS on a loaded machine spends more time
waking threads than computing (measured on 2 shared cores: the 46-clip fit took 0.3-1.0 s
with 2 BLAS threads and 0.25 s with 1; the 1000-frame limit-constraint build was 10x
slower with 2). The controller is made once per process: scanning the loaded libraries
costs more than a synthesis.
"""

from __future__ import annotations

import contextlib
from typing import Any

__all__ = ["blas_single_thread"]

_CONTROLLER: list[Any] = []


def blas_single_thread() -> contextlib.AbstractContextManager[Any]:
    """A context manager that limits BLAS to one thread inside it."""
    if not _CONTROLLER:
        from threadpoolctl import ThreadpoolController  # type: ignore[import-untyped]

        _CONTROLLER.append(ThreadpoolController())
    limiter: contextlib.AbstractContextManager[Any] = _CONTROLLER[0].limit(limits=1,
                                                                           user_api="blas")
    return limiter
