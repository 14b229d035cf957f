"""What the benchmarks timing this checkout against another one share
(``rsa_old_new.py``, ``3drsp_old_new.py``).

- The other side: ``--other`` (its interpreter, e.g. an older worktree's venv),
  ``--other-src`` (folders put first on its ``PYTHONPATH``, e.g. an older checkout's
  ``plugins/rsa/src``, whose plugin then shadows this checkout's), or ``--other-commit
  REV``: that commit's plugin sources exported (``git archive``) into a temporary folder
  that is put first on the path and removed at the end (:func:`other_side`).
- :class:`Worker`: a process running the script with ``--worker``, which reads one request
  a line on stdin and answers one JSON line each, so that every pack is timed inside a
  warmed-up process (``time.process_time``, no process start).
- :func:`turns`: the interleaved order, old then new on even rounds, new then old on odd
  ones, so that both sides see the same load on a shared machine.
- :func:`header` and :func:`write_page`: the page's provenance line and its atomic write.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import platform
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def add_arguments(ap: argparse.ArgumentParser, plugin_src: str, out: str) -> None:
    """The other side's options; ``plugin_src``: the plugin's source folder in a checkout
    (``plugins/rsa/src``), what ``--other-commit`` exports; ``out``: the default page."""
    ap.add_argument("--other", default=sys.executable,
                    help="python of the other side (default: this one)")
    ap.add_argument("--other-src", action="append", default=[], metavar="FOLDER",
                    help=f"put FOLDER first on the other side's PYTHONPATH (another checkout's "
                         f"{plugin_src}); may repeat")
    ap.add_argument("--other-commit", metavar="REV",
                    help=f"export {plugin_src} of commit REV of this repository into a temporary "
                         "folder first on the other side's PYTHONPATH (its plugin, this core)")
    ap.add_argument("--other-label", default=None,
                    help="the other side's name in the table (default: REV, else 'other')")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "benchmarks" / out)
    ap.set_defaults(plugin_src=plugin_src)


def export(commit: str, path: str, into: Path) -> Path:
    """``path`` of ``commit`` (``git archive``) extracted below ``into``; return it there."""
    run = subprocess.run(["git", "archive", "--format=tar", commit, "--", path], cwd=ROOT,
                         capture_output=True)
    if run.returncode:
        raise SystemExit(f"--other-commit {commit}: git archive failed: "
                         f"{run.stderr.decode(errors='replace').strip()}")
    with tarfile.open(fileobj=io.BytesIO(run.stdout)) as tar:
        tar.extractall(into, filter="data")
    return into / path


@contextlib.contextmanager
def other_side(args):
    """The folders first on the other side's ``PYTHONPATH``: ``--other-src`` and, for
    ``--other-commit``, its export (removed on leaving); sets ``args.other_label``."""
    src = [Path(s).resolve() for s in args.other_src]
    if args.other_label is None:
        args.other_label = _commit_label(args.other_commit) if args.other_commit else "other"
    with contextlib.ExitStack() as stack:
        if args.other_commit:
            tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="old_new-")))
            src.insert(0, export(args.other_commit, args.plugin_src, tmp))
        yield src


class Worker:
    """``python script --worker`` with ``path`` first on its ``PYTHONPATH``, one thread."""

    def __init__(self, script, python=sys.executable, path=()):
        env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1")
        if path:
            env["PYTHONPATH"] = os.pathsep.join([str(p) for p in path]
                                                + env.get("PYTHONPATH", "").split(os.pathsep))
        self.proc = subprocess.Popen([python, str(script), "--worker"], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, env=env)

    def read(self) -> dict:
        """The worker's next JSON line."""
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"worker {self.proc.args[0]} died")
        import json
        return json.loads(line)

    def ask(self, request) -> dict:
        """Send one request line, return the answer."""
        self.proc.stdin.write(f"{request}\n")
        self.proc.stdin.flush()
        return self.read()

    def close(self):
        self.proc.stdin.close()
        self.proc.wait()


def turns(i: int) -> tuple[str, str]:
    """The order of round ``i``: ("old", "new") on even rounds, ("new", "old") on odd."""
    return ("old", "new") if i % 2 == 0 else ("new", "old")


def _short(rev: str) -> str:
    return subprocess.run(["git", "rev-parse", "--short", rev], cwd=ROOT, capture_output=True,
                          text=True).stdout.strip()


def _commit_label(rev: str) -> str:
    """``rev`` as its short commit, after its name if it has one (``main 36a3ef3``)."""
    short = _short(rev) or rev
    return short if short.startswith(rev) else f"{rev} {short}"


def this_label() -> str:
    """This checkout's short commit."""
    return _short("HEAD") or "this checkout"


def header(title: str, script: str, label: str) -> list[str]:
    """The page's title and provenance lines (script, time, machine)."""
    return [f"# {title}", "",
            f"Generated by `benchmarks/{script} --other-label {label}` on "
            f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} ({platform.machine()}, "
            f"{os.cpu_count()} logical cores shared with other jobs, Python "
            f"{platform.python_version()}). Do not edit by hand: re-run the script.", ""]


def write_page(path: Path, text: str) -> None:
    """Print ``text`` and write it to ``path`` atomically."""
    print(text)
    tmp = path.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(path)
    print("wrote", path)


def run(worker, main):
    """The script's entry: ``worker()`` with ``--worker``, else ``main()``."""
    if "--worker" in sys.argv:
        worker()
    else:
        sys.exit(main())
