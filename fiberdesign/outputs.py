"""Where fiberdesign writes: output folders and files that never take a user's files with them.

The rule (docs/input_and_output.md, "Where results go"), the same for the API and every command:

* **Folders a command owns whole** (a run folder, ``calibrate --out``, ``envelope --out``): the folder is
  created, or an empty one is taken. A folder that holds anything is used only if fiberdesign wrote it,
  as this kind of output (its marker file :data:`MARKER` says so; a folder from before the marker counts
  when it holds nothing but the files that kind writes), and then only with ``overwrite``. The new
  content is written into a hidden ``.NAME.partial`` folder beside it and takes the old one's place only
  once complete; the old one is removed after that. A campaign folder (``sample --out``) is resumed, never
  replaced.
* The working directory, any folder that holds it (``.``, ``..``), the home folder and ``/`` are never
  output folders of that kind.
* **Files** (``scene new``, ``train --out``, ``flow --name``): an existing file is replaced only with
  ``overwrite``; a file name given on its own (``flow --name``) is a plain name, without a folder part.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from .errors import InputError


def cache_root() -> Path:
    """fiberdesign's cache folder (not created): ``$FIBERDESIGN_CACHE``, else ``$XDG_CACHE_HOME/fiberdesign``,
    else ``~/.cache/fiberdesign``. It holds what can be made again: flow fields (``flow/``) and pint's unit
    factors; nothing in it is a user's file."""
    root = os.environ.get("FIBERDESIGN_CACHE")
    if root:
        return Path(root)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "fiberdesign"

MARKER = ".fiberdesign.json"  # {"written_by": "fiberdesign", "kind": ..., "version": ...}
FAILED = "failed.json"  # a run folder's record of a run that did not finish (its cause; fiberdesign.batch writes it)
# the files each kind of output folder holds (a folder written before the marker is recognised by them)
FOLDER_FILES = {
    "run": {"scene.toml", "result.json", "series.csv", "summary.png", "log.lammps", "fibers.dump", "fiber.mol",
            FAILED},
    "envelope": {"envelope.png", "boundary.csv"},
    "calibration": {"bending.csv", "bending.json", "bending.png", "runs"},
    "campaign": {"campaign.json", "runs", "model", "adaptive"},
}
MAX_NAME_BYTES = 200


def write_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file renamed over it (a reader never sees half)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def refuse_enclosing(path: str | Path, where: str) -> Path:
    """``path`` resolved; an InputError when it is the working directory, one of its parents, the home
    folder or the root: folders that are never given up whole to an output."""
    resolved = Path(os.path.abspath(path))
    real, cwd = Path(os.path.realpath(path)), Path(os.path.realpath(os.getcwd()))
    home = Path(os.path.realpath(Path.home()))
    if real == cwd or real in cwd.parents or real == home or real == Path(real.anchor):
        raise InputError(where, "a folder of its own, not the working directory, a folder that holds it, the "
                         "home folder or the root", str(path))
    return resolved


def owner_kind(folder: Path) -> str | None:
    """The kind of output fiberdesign wrote in ``folder`` (its marker, or a pre-marker folder's files), or None."""
    try:
        record = json.loads((folder / MARKER).read_text())
        if isinstance(record, dict) and record.get("written_by") == "fiberdesign":
            return str(record.get("kind"))
    except (OSError, ValueError):
        pass
    names = {p.name for p in folder.iterdir()} - {MARKER}
    for kind, files in FOLDER_FILES.items():
        if names and names <= files and (kind != "campaign" or "campaign.json" in names):
            return kind
    return None


def _folder_target(path: str | Path, where: str) -> Path:
    """``path`` resolved as an output folder: not an enclosing folder (:func:`refuse_enclosing`), not a file."""
    resolved = refuse_enclosing(path, where)
    if resolved.exists() and not resolved.is_dir():
        raise InputError(where, "a folder (or a name for a new one), not a file", str(path))
    return resolved


def check_folder(path: str | Path, kind: str, *, overwrite: bool = False, where: str = "out") -> Path:
    """Check, without touching anything, that ``path`` may receive a new output folder of ``kind``
    (the module's rule); return it resolved."""
    resolved = _folder_target(path, where)
    if resolved.is_dir() and any(resolved.iterdir()):
        found = owner_kind(resolved)
        if found != kind:
            raise InputError(where, f"a new or empty folder, or a {kind} folder written by fiberdesign (it is "
                             "never emptied for you)", str(path),
                             hint=f"it holds {_listing(resolved)}" if found is None else f"it holds a {found} folder")
        if not overwrite:
            raise InputError(where, f"a folder that holds no earlier {kind} output (or --overwrite to replace "
                             "it)", str(path))
    partial = _partial(resolved)
    if partial.is_dir() and any(partial.iterdir()) and owner_kind(partial) != kind:
        raise InputError(where, f"a folder whose work folder {partial.name} is free (it holds what fiberdesign "
                         "did not write)", str(path))
    return resolved


def begin_folder(path: str | Path, kind: str, *, overwrite: bool = False, where: str = "out",
                 version: str = "") -> Path:
    """After :func:`check_folder`, the hidden work folder ``.NAME.partial`` beside ``path``, new and marked
    as fiberdesign's (a partial folder of an interrupted run of the same kind is cleared first)."""
    resolved = check_folder(path, kind, overwrite=overwrite, where=where)
    partial = _partial(resolved)
    if partial.exists():
        shutil.rmtree(partial)  # ours, of this kind, or empty: check_folder made sure
    partial.mkdir(parents=True, exist_ok=True)
    mark_folder(partial, kind, version)
    return partial


def commit_folder(partial: Path, path: str | Path) -> Path:
    """Put the completed work folder ``partial`` in the place of ``path``: an old folder there (checked by
    :func:`check_folder`) is moved aside, the new one renamed into place, then the old one removed."""
    final = Path(os.path.abspath(path))
    aside = None
    if final.exists():
        aside = final.with_name(f".{final.name}.old")
        if aside.exists():
            shutil.rmtree(aside)
        os.replace(final, aside)
    os.replace(partial, final)
    if aside is not None:
        shutil.rmtree(aside)
    return final


class RunFolder:
    """The folder a run writes, as a context around it: a new or overwritable ``out`` (checked before,
    :func:`check_folder`) is filled as its hidden ``.NAME.partial`` and put in place by :meth:`commit`
    (rank 0 only: under ``mpiexec`` every rank runs the context, and the others only share the path);
    with ``out`` None, a temporary folder of this process, removed when the run ends without an error (a
    failed run's log stays there for its report)."""

    def __init__(self, out: str | Path | None, kind: str, *, overwrite: bool = False, rank: int = 0,
                 version: str = ""):
        self.final = Path(out) if out is not None else None
        self.kind, self.overwrite, self.rank, self.version = kind, overwrite, rank, version
        self.path: Path | None = None

    def __enter__(self) -> "RunFolder":
        if self.final is None:
            import tempfile

            self.path = Path(tempfile.mkdtemp(prefix=f"fiberdesign-{self.kind}-"))
        elif self.rank == 0:
            self.path = begin_folder(self.final, self.kind, overwrite=self.overwrite, version=self.version)
        else:  # rank 0 makes it; every rank's engine names its files there
            self.path = Path(os.path.abspath(self.final)).with_name(f".{self.final.name}.partial")
        return self

    def commit(self, write) -> None:
        """On rank 0 of a run with ``out``: ``write(path)`` fills the folder, which then takes its place."""
        if self.rank == 0 and self.final is not None:
            write(self.path)
            commit_folder(self.path, self.final)

    def __exit__(self, kind, error, traceback) -> None:
        if self.final is None and kind is None:
            shutil.rmtree(self.path, ignore_errors=True)


def mark_folder(folder: Path, kind: str, version: str = "") -> None:
    """Write the marker that says fiberdesign owns ``folder`` as ``kind`` (for folders filled in place,
    such as a campaign's)."""
    if not (folder / MARKER).exists():
        write_atomic(folder / MARKER, json.dumps({"written_by": "fiberdesign", "kind": kind, "version": version}))


def check_campaign_folder(path: str | Path, where: str = "--out") -> Path:
    """A campaign folder: new, empty, or a campaign of fiberdesign's (resumed); anything else refused."""
    resolved = _folder_target(path, where)
    if resolved.is_dir() and any(resolved.iterdir()) and owner_kind(resolved) != "campaign":
        raise InputError(where, "a new or empty folder, or a campaign folder to resume", str(path),
                         hint=f"it holds {_listing(resolved)}")
    return resolved


def check_file(path: str | Path, *, overwrite: bool = False, where: str = "--out") -> Path:
    """``path`` as a file to write: refused when it is a folder, or exists and ``overwrite`` is not given."""
    path = Path(path)
    if path.is_dir():
        raise InputError(where, "a file name, not a folder", str(path))
    if path.exists() and not overwrite:
        raise InputError(where, "a file that does not exist yet (or --overwrite to replace it)", str(path))
    return path


def plain_name(name: str, where: str) -> str:
    """``name`` if it is a plain file name (no folder part, not ``.`` or ``..``, at most
    :data:`MAX_NAME_BYTES` bytes), else an InputError: names cannot climb out of their folder."""
    if (not name or name in (".", "..") or "/" in name or "\\" in name or "\0" in name
            or len(name.encode("utf-8", "surrogateescape")) > MAX_NAME_BYTES):
        raise InputError(where, f"a plain file name (no '/', not '.' or '..', at most {MAX_NAME_BYTES} bytes)",
                         name)
    return name


def _partial(final: Path) -> Path:
    return final.with_name(f".{final.name}.partial")


def _listing(folder: Path, most: int = 3) -> str:
    names = sorted(p.name for p in folder.iterdir())
    return ", ".join(names[:most]) + (f" and {len(names) - most} more" if len(names) > most else "")
