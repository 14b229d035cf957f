"""The lifetime of the temporary pieces folder of an MPI result (``fields_folder=None``).

Rank 0 makes the folder in ``$TMPDIR`` (``porosim-lbm-fields-*``).  Every rank's Dataset
reads every rank's piece lazily, so the folder must outlive the results of all ranks, and
it is to be removed when none of them needs it any more.  Each rank holds it with a marker
file ``.held.<rank>`` (:class:`Hold`, made before the run; the folder check that follows is
collective, so all markers exist before any rank can let go).  A rank lets go when nothing
in its process reads the pieces: when the last of its readers (xarray's file manager of
each piece, kept alive by the Dataset and by every lazy array taken from it) is garbage
collected, when the run fails, or at the interpreter's exit.  The rank that removes the last
marker removes the folder (claimed by a rename, so two ranks letting go at once remove it
once).  A job that is killed (a signal, ``MPI_Abort`` after a ``RankTimeout``) leaves it.
"""

from __future__ import annotations

import os
import shutil
import threading
import warnings
import weakref
from pathlib import Path

MARK = ".held."


def _let_go(folder: Path, marker: Path) -> None:
    """Remove ``marker``; remove ``folder`` if no rank holds it any more."""
    marker.unlink(missing_ok=True)
    try:
        if any(p.name.startswith(MARK) for p in folder.iterdir()):
            return
        claimed = folder.with_name(f"{folder.name}.removing.{marker.name[len(MARK):]}")
        os.rename(folder, claimed)
    except OSError:  # removed meanwhile, or claimed by another rank
        return
    shutil.rmtree(claimed, ignore_errors=True)
    if claimed.exists():
        warnings.warn(f"lbm: the temporary fields folder {str(claimed)!r} could not be "
                      "removed completely; delete it by hand", RuntimeWarning, stacklevel=2)


class Hold:
    """This rank's hold on the temporary ``folder``: :meth:`attach` the objects that read
    from it; the hold is let go when the last of them is garbage collected, at
    :meth:`release`, when the Hold itself is collected, or at exit."""

    def __init__(self, folder: Path, rank: int):
        marker = Path(folder) / f"{MARK}{rank}"
        marker.touch(exist_ok=False)
        self.folder = Path(folder)
        self._readers = 0
        self._lock = threading.Lock()  # readers may be collected in any thread
        self._final = weakref.finalize(self, _let_go, self.folder, marker)

    @property
    def held(self) -> bool:
        return self._final.alive

    def release(self) -> None:
        """Let go now (idempotent)."""
        self._final()

    def attach(self, reader) -> None:
        """Hold the folder at least as long as ``reader`` lives (weak-referenceable, with a
        ``close()``: called at exit, before the folder is removed)."""
        with self._lock:
            self._readers += 1
        weakref.finalize(reader, self._reader_gone, weakref.ref(reader))

    def _reader_gone(self, ref) -> None:
        reader = ref()
        if reader is not None:  # at exit, still alive: close its file first
            reader.close()
        with self._lock:
            self._readers -= 1
            last = self._readers == 0
        if last:
            self.release()
