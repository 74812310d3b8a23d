"""Result files: atomic writes, strict JSON and the output-directory policy of the
``ftform`` commands.

Plain Python (no numpy, matplotlib or torch at import), shared by :mod:`baselines.cli`
and :mod:`agents`.

* :func:`write_text` / :func:`write_json` write to a temporary file beside the target
  and rename it over the target, so a reader never sees half a file.
* :func:`strict` turns a result into strict JSON: a non-finite float becomes ``null``
  and a sibling key ``<name>_reason`` says what it was (``+inf`` settling time: never
  settled, …); ``json.dumps(..., allow_nan=False)`` then refuses anything left over.
* :class:`RunDir` is the overwrite policy: a command refuses an ``--out`` that already
  holds any of its own result files unless ``overwrite=True``; the run writes into a
  hidden staging folder inside ``--out`` that replaces the previous results only when
  the run succeeds, and on overwrite the previous run's result files that this run does
  not write again (a ``formation.gif`` of an earlier run with GIFs, …) are removed.
  Files in ``--out`` that are not the command's results are never touched.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional, Sequence

__all__ = [
    "UsageError",
    "OutputExistsError",
    "require",
    "import_user_module",
    "default_mode",
    "write_text",
    "write_bytes",
    "write_json",
    "strict",
    "dumps_strict",
    "RunDir",
    "claim_out_dir",
    "remove_entries",
]


class UsageError(ValueError):
    """A problem with what the user asked for (a flag value, an ``--out`` directory, a
    checkpoint file): the command line reports it without a traceback, exit status 2."""


class OutputExistsError(UsageError, FileExistsError):
    """``--out`` already holds results of the same command and ``--overwrite`` was not given."""


def require(module: str, extra: str, needed_for: str) -> None:
    """:class:`UsageError` naming the extra to install when ``module`` cannot be imported,
    raised before a command computes or writes anything.

    Parameters
    ----------
    module : str
        The top-level module (``"matplotlib"``).
    extra : str
        The ``ftform`` extra that installs it (``"plots"``).
    needed_for : str
        What needs it, for the message (``"ftform robustness (its figures)"``).
    """
    import importlib.util

    if importlib.util.find_spec(module) is None:
        raise UsageError(f"{needed_for} needs {module}: pip install 'ftform[{extra}]'")


# --------------------------------------------------------------------------- atomic writes
def import_user_module(item: str, prefix: str):
    """The module a user names on the command line: a ``.py`` file path (imported under a
    private name ``<prefix>_<stem>_<hash>``, registered in ``sys.modules``) or a dotted
    module name.  ``FileNotFoundError`` for a ``.py`` path that is not a file; whatever the
    module raises while importing propagates (the callers word their own errors)."""
    import importlib
    import importlib.util
    import sys

    if not item.endswith(".py"):
        return importlib.import_module(item)
    path = os.path.abspath(os.path.expanduser(item))
    if not os.path.isfile(path):
        raise FileNotFoundError(path)
    name = f"{prefix}_{os.path.splitext(os.path.basename(path))[0]}_{abs(hash(path))}"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def default_mode(directory: bool = False) -> int:
    """The permission bits a plain ``open`` / ``mkdir`` would give (umask applied);
    temporary files and folders start private and get these before the rename."""
    um = os.umask(0)
    os.umask(um)
    return (0o777 if directory else 0o666) & ~um


def _atomic(path: Path, write) -> Path:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, default_mode())
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file and a rename."""
    data = text.encode("utf-8")
    return _atomic(Path(path), lambda f: f.write(data))


def write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    return _atomic(Path(path), lambda f: f.write(data))


# --------------------------------------------------------------------------- strict JSON
#: What a non-finite value of a known result field means (the ``<name>_reason`` text).
REASONS = {
    ("settling_time_s", "inf"): "+inf: the error did not stay below the tolerance before the end of the run",
    ("reaching_time_s", "inf"): "+inf: the sliding variable never fell below the tolerance",
    ("final_error", "inf"): "+inf: the run diverged",
    ("mean", "inf"): "+inf: no finite sample (every seed diverged or never settled)",
    ("median", "inf"): "+inf: at least half of the seeds did not settle or diverged",
    ("std", "nan"): "NaN: no finite sample to take a spread of",
}


def _kind(x: float) -> str:
    return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")


def _reason(key: str, kind: str) -> str:
    text = REASONS.get((key, kind))
    if text is not None:
        return text
    return {"nan": "NaN: undefined (e.g. a mean over no sample)", "inf": "+inf: unbounded (e.g. not reached or diverged)",
            "-inf": "-inf: unbounded below"}[kind]


def _as_float(o) -> Optional[float]:
    if isinstance(o, bool):
        return None
    if isinstance(o, float):
        return o
    # numpy scalars without importing numpy
    if type(o).__module__ == "numpy" and hasattr(o, "item") and getattr(o, "ndim", 1) == 0:
        v = o.item()
        return v if isinstance(v, float) else None
    return None


def strict(obj: Any) -> Any:
    """A copy of ``obj`` that is strict JSON (see the module doc).

    Dicts, lists, tuples, numpy scalars and arrays (``.tolist()``) are converted; every
    non-finite float becomes ``None`` with a ``<key>_reason`` sibling in its dict (for a
    list: one reason for the list, naming the entries)."""

    def conv(o):
        if isinstance(o, Mapping):
            out = {}
            for k, v in o.items():
                k = str(k)
                f = _as_float(v)
                if f is not None and not math.isfinite(f):
                    out[k] = None
                    out.setdefault(f"{k}_reason", _reason(k, _kind(f)))
                    continue
                if isinstance(v, (list, tuple)) or (type(v).__module__ == "numpy" and hasattr(v, "tolist")):
                    seq = v.tolist() if hasattr(v, "tolist") else list(v)
                    if isinstance(seq, list):
                        bad = _nonfinite_entries(seq)
                        if bad:
                            out.setdefault(f"{k}_reason", "null entries: " + "; ".join(
                                f"{', '.join(map(str, idx[:8]))}{' …' if len(idx) > 8 else ''} {_reason(k, kind)}"
                                for kind, idx in bad.items()))
                        out[k] = conv(seq)
                        continue
                out[k] = conv(v)
            return out
        if isinstance(o, (list, tuple)):
            return [conv(v) for v in o]
        if type(o).__module__ == "numpy" and hasattr(o, "tolist"):
            return conv(o.tolist())
        f = _as_float(o)
        if f is not None:
            return f if math.isfinite(f) else None
        if type(o).__module__ == "numpy" and hasattr(o, "item"):
            return o.item()
        if isinstance(o, Path):
            return os.fspath(o)
        return o

    return conv(obj)


def _nonfinite_entries(seq: list) -> dict:
    bad: dict = {}
    for i, v in enumerate(seq):
        f = _as_float(v)
        if f is not None and not math.isfinite(f):
            bad.setdefault(_kind(f), []).append(i)
    return bad


def dumps_strict(obj: Any, indent: Optional[int] = 2) -> str:
    """``json.dumps(strict(obj), allow_nan=False)``: strict JSON text."""
    return json.dumps(strict(obj), indent=indent, allow_nan=False)


def write_json(path, obj: Any) -> Path:
    """Strict JSON of ``obj`` (see :func:`strict`) written atomically, with a final newline."""
    return write_text(path, dumps_strict(obj) + "\n")


# --------------------------------------------------------------------------- output dirs
def _owned(out: Path, names: Iterable[str]) -> list:
    return [n for n in names if os.path.lexists(out / n)]


def remove_entries(root: Path, names: Iterable[str]) -> None:
    """Remove the files or folders ``names`` under ``root`` (those that exist)."""
    for n in names:
        p = root / n
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        elif os.path.lexists(p):
            p.unlink()


def _mkdir(out: Path, flag: str) -> bool:
    """Create ``out`` (and parents); True if it did not exist.  UsageError naming ``flag``."""
    if out.exists() and not out.is_dir():
        raise UsageError(f"{flag} {out}: exists and is not a directory")
    existed = out.is_dir()
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=out, prefix=".ftform-probe-", delete=True)
        probe.close()
    except OSError as e:
        raise UsageError(f"{flag} {out}: cannot create or write the directory ({e.strerror or e})") from None
    return not existed


def claim_out_dir(out, results: Sequence[str], command: str, overwrite: bool = False, flag: str = "--out") -> Path:
    """Create ``out`` for a command that writes its results in place (``ftform train``).

    Refuses (:class:`OutputExistsError`) a directory that already holds one of
    ``results`` unless ``overwrite``; with ``overwrite`` those entries are removed first,
    so no artefact of the previous run survives.  Returns ``out`` as a Path."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{flag} {out}: exists and is not a directory")
    held = _owned(out, results) if out.is_dir() else []
    if held and not overwrite:
        raise OutputExistsError(_exists_message(out, held, command, flag))
    _mkdir(out, flag)
    if held:
        remove_entries(out, held)
    return out


def _exists_message(out: Path, held, command: str, flag: str) -> str:
    shown = ", ".join(held[:5]) + (" …" if len(held) > 5 else "")
    return (f"{flag} {out} already holds results of `ftform {command}` ({shown}); pass --overwrite to replace "
            f"them, or choose another {flag}")


class RunDir:
    """The output directory of one run of a command (see the module doc).

    Parameters
    ----------
    out : path
        The ``--out`` directory (created with its parents if needed).
    results : sequence of str
        Every file or folder name the command may write into ``out`` (optional ones
        included): its presence marks ``out`` as holding this command's results.
    command : str
        The command's name, for messages.
    overwrite : bool
        Replace previous results instead of refusing.
    flag : str
        The flag ``out`` came from, for messages.

    Use as a context manager: ``with RunDir(...) as stage:`` gives the staging folder to
    write into; on success its entries replace those of ``out`` and the previous run's
    other result entries are removed, on error ``out`` is left as it was (and removed
    again if this run created it)."""

    def __init__(self, out, results: Sequence[str], command: str, overwrite: bool = False, flag: str = "--out"):
        self.out = Path(out)
        self.results = tuple(results)
        self.command = command
        self.overwrite = bool(overwrite)
        self.flag = flag
        self.stage: Optional[Path] = None
        self._created: list = []

    def check(self) -> None:
        """Raise now if ``out`` is unusable or holds results (no side effect)."""
        if self.out.exists() and not self.out.is_dir():
            raise UsageError(f"{self.flag} {self.out}: exists and is not a directory")
        held = _owned(self.out, self.results) if self.out.is_dir() else []
        if held and not self.overwrite:
            raise OutputExistsError(_exists_message(self.out, held, self.command, self.flag))

    def __enter__(self) -> Path:
        self.check()
        missing = []
        p = self.out.absolute()
        while not p.exists():
            missing.append(p)
            p = p.parent
        _mkdir(self.out, self.flag)
        self._created = missing  # deepest first
        self.stage = Path(tempfile.mkdtemp(dir=self.out, prefix=".ftform-partial-"))
        return self.stage

    def __exit__(self, exc_type, exc, tb) -> bool:
        stage, self.stage = self.stage, None
        if exc_type is not None:
            shutil.rmtree(stage, ignore_errors=True)
            for d in self._created:  # folders this run created, if still empty
                try:
                    d.rmdir()
                except OSError:
                    break
            return False
        try:
            self.check()  # another process may have written meanwhile
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise
        written = set(os.listdir(stage))
        remove_entries(self.out, [n for n in self.results if n not in written])
        for name in sorted(written):
            dst = self.out / name
            if dst.is_dir() and not dst.is_symlink():
                shutil.rmtree(dst)
            os.replace(stage / name, dst)
        stage.rmdir()
        return False
