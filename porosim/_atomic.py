"""Atomic file writes: a temporary beside the target, renamed over it only once complete.

The temporary is ``.NAME.PID.tmp``; one left by a process that died mid-write (killed by a
signal) is removed by the next write to the same path. A write that fails (full disk,
file-size limit, no permission) raises :class:`~porosim.errors.WriteError` naming the path,
and leaves the target as it was.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from pathlib import Path

from .errors import ParameterError, WriteError


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    except OSError:
        return True
    return True


def remove_stale_temporaries(path: Path) -> list[Path]:
    """Delete ``.NAME.PID.tmp`` files beside ``path`` whose process no longer runs."""
    pattern = re.compile(rf"^\.{re.escape(path.name)}\.(\d+)\.tmp$")
    removed = []
    try:
        candidates = list(path.parent.iterdir())
    except OSError:
        return removed
    for tmp in candidates:
        m = pattern.match(tmp.name)
        if m and int(m.group(1)) != os.getpid() and not _alive(int(m.group(1))):
            try:
                tmp.unlink()
                removed.append(tmp)
            except OSError:
                pass
    return removed


def atomic_write(path: Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` to fill a temporary, then rename it to ``path``."""
    path = Path(path)
    parent = path.parent
    if not parent.exists():
        raise ParameterError(f"path={str(path)!r} is invalid: folder {str(parent)!r} does not exist")
    if path.is_dir():
        raise ParameterError(f"path={str(path)!r} is invalid: it is a folder; give a file "
                             f"name in it, e.g. {str(path / ('bed' + (path.suffix or '.nc')))!r}")
    remove_stale_temporaries(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    except (OSError, RuntimeError) as exc:  # netCDF/HDF5 report a full disk as RuntimeError
        raise WriteError(f"writing {str(path)!r} failed ({type(exc).__name__}: {exc}); the "
                         "disk may be full or a file-size limit reached; the file is unchanged"
                         ) from exc
    finally:
        if tmp.exists():
            tmp.unlink()
    return path
