"""A notice on standard error when numba starts compiling (a plugin's first use on a
machine), for :meth:`porosim.Packer.pack` and :meth:`porosim.Solver.run`; imports nothing
of porosim (the roles use it), re-exported by :mod:`porosim.jit`."""

from __future__ import annotations

import sys


class CompileNotice:
    """Say once on standard error when numba starts compiling inside the block, so that a
    plugin's first use on a machine (its kernels compile for seconds to half a minute) is
    not a silent wait. Only a real compilation counts (numba's ``numba:compile`` event, a
    cache miss): kernels loaded from the disk cache say nothing. Each ``label`` is said
    once per process; :func:`porosim.jit.warm`, which announces its own hooks, is quiet::

        with CompileNotice("3drsp-method1"):
            ...                   # calls of numba kernels
    """

    KIND = "numba:compile"
    said: set[str] = set()
    quiet = False
    _listener_class = None

    def __init__(self, label: str) -> None:
        self.label = label
        self._listener = None

    def say(self) -> None:
        """Print the notice (once for this label)."""
        if self.label in CompileNotice.said:
            return
        CompileNotice.said.add(self.label)
        line = (f"porosim: {self.label} is compiling its numba kernels (first use on this "
                "machine; once, they are then cached; `porosim warm` compiles every plugin's "
                "ahead) ...")
        if "tqdm" in sys.modules:       # above a progress bar, which is then redrawn
            sys.modules["tqdm"].tqdm.write(line, file=sys.stderr)
        else:
            print(line, file=sys.stderr, flush=True)

    def __enter__(self) -> "CompileNotice":
        if self.quiet or self.label in self.said or "numba" not in sys.modules:
            return self
        from numba.core import event
        self._listener = _listener_class()(self)
        event.register(self.KIND, self._listener)
        return self

    def __exit__(self, *exc) -> None:
        if self._listener is not None:
            from numba.core import event
            event.unregister(self.KIND, self._listener)
            self._listener = None


def _listener_class():
    """numba's event listener that calls ``notice.say()`` when a compilation starts
    (defined once, after numba is imported)."""
    if CompileNotice._listener_class is None:
        from numba.core import event

        class _Listener(event.Listener):
            def __init__(self, notice):
                self.notice = notice

            def on_start(self, ev):
                self.notice.say()

            def on_end(self, ev):
                pass

        CompileNotice._listener_class = _Listener
    return CompileNotice._listener_class
