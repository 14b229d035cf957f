"""Timing numba kernels without their compilation, and warming the kernels up.

A first call of a numba kernel compiles it (or loads it from the on-disk cache,
``cache=True``); that time is no measure of the kernel. :class:`KernelClock` measures wall
time with numba's compile and cache-load time (its ``numba:compiler_lock`` events) taken
out, so that ``info["kernel_time"]``, rates and MLUPS describe the kernels alone::

    clock = KernelClock().start()
    ...                       # calls of numba kernels
    seconds = clock.stop()    # wall time minus compile time (s); clock.compile_time too

Plugins declare a warm-up hook in the entry-point group ``porosim.warmup`` (a function
without arguments that runs their common kernels on a tiny problem); ``porosim warm``
(run by ``make install``) calls every installed one, so a new user's first run finds the
kernels compiled on disk.
"""

from __future__ import annotations

import sys
import time

from ._compile_notice import CompileNotice


class KernelClock:
    """Wall time of a stretch of work with numba compilation taken out (s)."""

    KIND = "numba:compiler_lock"

    def __init__(self) -> None:
        self._listener = None
        self._t0 = None
        self.wall_time = 0.0
        self.compile_time = 0.0

    def start(self) -> "KernelClock":
        if "numba" in sys.modules or _numba_available():
            from numba.core import event
            self._listener = event.TimingListener()   # outermost START..END, summed
            event.register(self.KIND, self._listener)
        self._t0 = time.perf_counter()
        return self

    def stop(self) -> float:
        """Stop; return the wall time minus the compile time inside the stretch (s)."""
        self.wall_time = time.perf_counter() - self._t0
        total = 0.0
        if self._listener is not None:
            from numba.core import event
            event.unregister(self.KIND, self._listener)
            total = self._listener.duration if self._listener.done else 0.0
            self._listener = None
        self.compile_time = min(total, self.wall_time)
        return self.seconds

    @property
    def seconds(self) -> float:
        return max(self.wall_time - self.compile_time, 0.0)

    def __enter__(self) -> "KernelClock":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def _core_warmup() -> None:
    """The core's kernels: contact pairs, the voxel image, g(r)."""
    import numpy as np
    from .analysis import radial_distribution
    from .domains import Box
    from .packing import Packing
    rng = np.random.default_rng(0)
    for periodic in (False, True):
        p = Packing(rng.uniform(0.2, 0.8, (40, 3)), np.full(40, 0.05), Box((1, 1, 1), periodic=periodic))
        p.contact_pairs(0.01)
        p.to_image(resolution=8)
        p.to_image(resolution=8, partial_volume=True)
        radial_distribution(p, r_max=0.2, bins=8)


def _numba_available() -> bool:
    import importlib.util
    return importlib.util.find_spec("numba") is not None


def _say(line: str) -> None:
    print(line, flush=True)


def warm(names=None, *, out=_say) -> dict[str, float]:
    """Run the ``porosim.warmup`` hook of every installed plugin (or of ``names``); returns
    the seconds each took. A hook's warnings are silenced (its tiny problems are not a
    user's); a hook that fails is reported and skipped. Each hook is announced before it
    runs (on a fresh machine one may compile for half a minute)."""
    import warnings
    from importlib.metadata import entry_points

    class _Core:
        name = "porosim"

        @staticmethod
        def load():
            return _core_warmup
    hooks = {"porosim": _Core(), **{ep.name: ep for ep in entry_points(group="porosim.warmup")}}
    chosen = sorted(hooks) if names is None else list(names)
    times: dict[str, float] = {}
    quiet, CompileNotice.quiet = CompileNotice.quiet, True    # each hook is announced here
    try:
        for name in chosen:
            if name not in hooks:
                out(f"porosim warm: no warm-up hook named {name!r}; installed: {', '.join(sorted(hooks))}")
                continue
            out(f"porosim warm: {name:<14} compiling its kernels (or loading them from the cache) ...")
            t0 = time.perf_counter()
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    hooks[name].load()()
            except Exception as exc:  # one broken plugin must not stop the others
                out(f"porosim warm: {name} failed ({type(exc).__name__}: {exc})")
                continue
            times[name] = time.perf_counter() - t0
            out(f"porosim warm: {name:<14} {times[name]:6.1f} s")
    finally:
        CompileNotice.quiet = quiet
    return times


if __name__ == "__main__":
    warm(sys.argv[1:] or None)
