"""The swimmers' row kernels on numba's threads: the same loop, serial or spread over threads.

The swimmers' kernels (sampling, :func:`.sensing.sense_kernel`,
:func:`.swimmers.advance_population`'s loop) compute each swimmer's row from
that row alone: no sum, no count, no draw shared between rows (the
exploration draws are counter-based, keyed by swimmer id and step). Their
loops are written with ``numba.prange``, which is ``range`` in the serial
compilation; :class:`RowKernel` compiles the same Python function a second
time with ``parallel=True``, and numba's threads then take blocks of rows.
Each row is computed by the same operations either way (no ``fastmath``, no
floating-point reduction), so a run is bitwise the same for any number of
threads (``tests/test_engine.py::test_threads_change_nothing``, 2D and 3D).

Threads pay only where a core is free: two vCPUs running compute at once slow
each other, and an OpenMP team whose cores are busy waits for its slowest
thread (``docs/performance.md``). ``run.swimmer_threads`` is therefore 1 by
default; the graph's processes already share the cores.
"""

from __future__ import annotations

import types
from typing import Any

import numba
from numba.core.caching import NullCache

from .params import ParameterError

__all__ = ["RowKernel", "available_threads", "check_threads"]


def available_threads() -> int:
    """Numba's pool size in this process (``NUMBA_NUM_THREADS``, the cores by default)."""
    return int(numba.config.NUMBA_NUM_THREADS)


def check_threads(threads: Any, name: str = "run.swimmer_threads", pool: int | None = None) -> int:
    """``threads`` as an int in ``[1, pool]``, or a :class:`.params.ParameterError` that names
    ``name`` and that range. ``pool``: numba's threads where the kernels will run, by default this
    process's (:func:`available_threads`); a sweep checks its points' pool before it starts them."""
    top = available_threads() if pool is None else int(pool)
    detail = f"NUMBA_NUM_THREADS = {top} in this process" if pool is None else \
        f"a point's process has {top} numba thread(s)"
    if isinstance(threads, bool) or not isinstance(threads, (int, float)) or int(threads) != threads \
            or not 1 <= threads <= top:
        raise ParameterError(f"parameter '{name}' = {threads!r} is invalid: allowed an integer in [1, {top}] "
                             f"({detail})")
    return int(threads)


class RowKernel:
    """A numba kernel over rows, callable serially or on ``threads`` of numba's threads.

    ``kernel``: an ``numba.njit`` dispatcher whose loop over rows is a
    ``numba.prange``. Its threaded twin is compiled from the same Python
    function, with the same options and ``parallel=True``, at its first use
    (under another name, so the two have separate on-disk caches).
    """

    def __init__(self, kernel: Any) -> None:
        self.serial = kernel
        self._threaded: Any = None

    @property
    def threaded(self) -> Any:
        """The ``parallel=True`` compilation of the same function (compiled on first call)."""
        if self._threaded is None:
            source = self.serial.py_func
            twin = types.FunctionType(source.__code__, source.__globals__, source.__name__ + "_threaded",
                                      source.__defaults__, source.__closure__)
            twin.__qualname__ = source.__qualname__ + "_threaded"
            twin.__doc__, twin.__module__ = source.__doc__, source.__module__
            options = {key: value for key, value in self.serial.targetoptions.items() if key != "nopython"}
            options["parallel"] = True          # (njit implies nopython, and warns when it is given)
            # cache=True is the dispatcher's, not a target option: carry it over (a threaded
            # compilation costs about a minute a kernel, once per machine with the cache).
            options["cache"] = not isinstance(getattr(self.serial, "_cache", None), NullCache)
            self._threaded = numba.njit(**options)(twin)
        return self._threaded

    def __call__(self, threads: int, *args: Any) -> Any:
        """Run the kernel on ``args``: serially for ``threads`` ≤ 1, else on that many of numba's threads."""
        if threads <= 1:
            return self.serial(*args)
        numba.set_num_threads(threads)
        return self.threaded(*args)
