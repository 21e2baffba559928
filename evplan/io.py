"""Reading text input and writing results safely: atomic files, one set per run, never a
user's file touched.

Every command that writes results goes through :class:`OutputSet`:

* it is opened **before** any computation, with the names the run will write, so a bad
  output folder (an existing file, an unwritable folder, an empty string) or a path held by a
  file evplan did not write fails at once, with nothing computed and nothing written;
* files are staged under temporary names in their final folder and renamed into place
  together when the run ends without error (an interrupted or failed run leaves the
  previous set as it was, and no half-written file);
* a manifest, ``.evplan-manifest.json`` in the output folder, records what evplan wrote
  there, each file's SHA-256 and whether it belongs to a run's *result set* (the files of
  a command with an output folder) or is a single file written on request (a vehicle
  template, an import). A later run replaces only files the manifest lists and whose
  content is unchanged. When a result set is committed, the files of an earlier result
  set that this run does not write are removed, whichever command wrote them (a failed
  optimisation's stale profile, the PDF of an earlier ``optimize`` when ``simulate``
  writes into the folder), so the folder holds one run's results; a file the user changed
  since evplan wrote it is left alone, and single files are kept. A path held by any
  other file is refused (:class:`OutputError`) with the file named.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import tempfile
from collections.abc import Iterable
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from evplan.errors import InputError, OutputError
from evplan.validate import did_you_mean

#: Name of the manifest file evplan keeps in every output folder it writes.
MANIFEST_NAME = ".evplan-manifest.json"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def read_text_file(path: str | Path) -> str:
    """A UTF-8 text file's content (BOM ignored); a located :class:`InputError` otherwise."""
    path = Path(path)
    src = str(path)
    if path.is_dir():
        raise InputError("is a folder, not a file: give the file's path", source=src)
    if not path.is_file():
        raise InputError("no such file", source=src)
    try:
        return path.read_bytes().decode("utf-8-sig")
    except OSError as exc:
        raise InputError(f"cannot read the file ({exc.strerror or exc})", source=src) from None
    except UnicodeDecodeError as exc:
        raise InputError(
            f"not UTF-8 text ({exc.reason} at byte {exc.start}); save the file as UTF-8",
            source=src,
        ) from None


def is_path(name_or_path: str | Path, suffix: str) -> bool:
    """The one "name or path" rule of evplan's loaders.

    A :class:`~pathlib.Path`, or a string that contains a path separator or ends in
    ``suffix`` (case-insensitive), is a file path; any other string is the name of a
    packaged item. Names are never looked up in the current folder.
    """
    if isinstance(name_or_path, Path):
        return True
    s = str(name_or_path)
    return "/" in s or "\\" in s or s.lower().endswith(suffix.lower())


def resolve(
    name_or_path: str | Path, *, kind: str, suffix: str, packaged: dict[str, Path]
) -> tuple[Path, str]:
    """Where a loader reads ``name_or_path`` from, by the rule of :func:`is_path`.

    Parameters
    ----------
    name_or_path : str or Path
        What the user gave.
    kind : str
        What is loaded (``"vehicle"``, ``"cycle"``, ``"route"``), for messages.
    suffix : str
        File suffix of such files (``".toml"``, ``".csv"``).
    packaged : dict of str to Path
        Packaged names and their files.

    Returns
    -------
    (Path, str)
        The file and how errors should name it (the path as given, or ``NAME.toml``).
    """
    what = suffix.lstrip(".").upper()
    if not isinstance(name_or_path, str | Path):
        raise InputError(
            f"expected a {kind} name or a {what} path, got {type(name_or_path).__name__}",
            source=kind,
        )
    if is_path(name_or_path, suffix):
        path = Path(name_or_path)
        if path.is_dir():
            raise InputError("is a folder, not a file: give the file's path", source=str(path))
        if not path.is_file():
            raise InputError("no such file", source=str(name_or_path))
        return path, str(name_or_path)
    name = str(name_or_path)
    if name not in packaged:
        hint = did_you_mean(name, packaged)
        raise InputError(
            f"unknown {kind} {name!r}.{hint} Packaged: {', '.join(packaged) or 'none'}; "
            f"or give the path of a {what} file",
            source=kind,
        )
    return packaged[name], packaged[name].name


def packaged_files(package: str, folder: str, suffix: str) -> dict[str, Path]:
    """Packaged data files ``package/folder/*suffix`` by name (file stem), sorted."""
    root = resources.files(package) / folder
    return {
        p.name[: -len(suffix)]: Path(str(p))
        for p in sorted(root.iterdir(), key=lambda q: q.name)
        if p.name.endswith(suffix)
    }


def parse_toml(text: str, source: str) -> dict:
    """TOML text as a dict; a located :class:`InputError` when it is not valid TOML."""
    import tomllib

    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML: {exc}", source=source) from None


def atomic_write(path: str | Path, data: str | bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and a rename.

    Use this only for a path evplan owns (see :class:`OutputSet` for result folders).
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode("utf-8") if isinstance(data, str) else data)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def json_default(o: Any) -> Any:
    """``json.dumps`` fallback for numpy scalars and arrays."""
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")


def _finite(o):
    """Replace NaN/inf floats by None so that the JSON is standard."""
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_finite(v) for v in o]
    if isinstance(o, float | np.floating) and not math.isfinite(float(o)):
        return None
    return o


def to_json(doc: Any) -> str:
    """Standard JSON text (NaN and inf written as null), indented, newline-terminated."""
    return json.dumps(_finite(doc), indent=2, default=json_default) + "\n"


def write_files(out_dir: str | Path, names: Iterable[str], files: dict[str, str]) -> Path:
    """Write ``files`` (``{name: text}``) into ``out_dir`` as one :class:`OutputSet` that
    may hold ``names`` (so a file of an earlier run that this one does not write is
    removed, never a foreign file); returns ``out_dir``."""
    with OutputSet(out_dir, names) as out:
        for name, text in files.items():
            out.write(name, text)
    return Path(out_dir)


def _can_write_in(folder: Path) -> bool:
    """Whether a file can be created in ``folder`` (tried with a temporary one, removed at
    once: a permission check alone passes for root in /proc or /sys)."""
    try:
        fd, name = tempfile.mkstemp(prefix=".evplan-probe-", dir=folder)
    except OSError:
        return False
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(name)
    return True


class OutputSet:
    """The files one run writes into one folder, written together or not at all.

    Parameters
    ----------
    out_dir : str or Path
        The output folder (created when the first file is staged, not before).
    names : iterable of str
        Relative paths (``"summary.json"``, ``"udds/timeseries.csv"``) the run may write.
        Each is checked now: a path held by a file evplan did not write is refused.
    results : bool
        A run's result set (default): committing it removes an earlier result set's
        files that it does not write. ``False`` for a single file written on request.

    Raises
    ------
    OutputError
        ``out_dir`` is empty, is a file, cannot be created or written, or one of the
        ``names`` is held by a file that is not evplan's (or that was changed since
        evplan wrote it). Nothing is written then.

    Examples
    --------
    >>> with OutputSet("out", ["summary.json"]) as out:   # doctest: +SKIP
    ...     out.write("summary.json", text)
    >>> out.written                                        # doctest: +SKIP
    """

    def __init__(self, out_dir: str | Path, names: Iterable[str], *, results: bool = True):
        try:
            self._open(out_dir, names, results)
        except (OSError, RecursionError) as exc:  # a name too long, a path too deep, ...
            why = getattr(exc, "strerror", None) or type(exc).__name__
            raise OutputError(
                f"cannot use this output folder ({why}); choose another", source=str(out_dir)
            ) from None

    def _open(self, out_dir, names, results: bool) -> None:
        self.results = results
        if out_dir is None or not str(out_dir).strip():
            raise OutputError("is empty: give the folder to write into", source="out_dir")
        self.dir = Path(out_dir)
        self.names = list(dict.fromkeys(str(n) for n in names))
        if self.dir.exists() and not self.dir.is_dir():
            raise OutputError(
                "is a file, not a folder: give a folder for the results", source=str(self.dir)
            )
        base = self.dir.absolute()
        while not base.exists():
            base = base.parent
        if not base.is_dir():
            raise OutputError(
                f"{base} is a file, so the folder cannot be created; choose another output folder",
                source=str(self.dir),
            )
        if not os.access(base, os.W_OK | os.X_OK) or not _can_write_in(base):
            raise OutputError(
                f"no permission to write in {base}; choose another output folder",
                source=str(self.dir),
            )
        self._created: list[Path] = []
        self._manifest_path = self.dir / MANIFEST_NAME
        self._result_files: set[str] = set()
        self._owned = self._read_manifest()
        for name in self.names:
            self._check(name)
        self._staged: dict[str, Path] = {}
        self.written: list[Path] = []

    # ------------------------------------------------------------- checking
    def _read_manifest(self) -> dict[str, str]:
        if self._manifest_path.exists() and not self._manifest_path.is_file():
            raise OutputError(
                "evplan keeps its manifest here, but this is a folder; move it away or choose "
                "another output folder",
                source=str(self._manifest_path),
            )
        if not self._manifest_path.is_file():
            return {}
        try:
            doc = json.loads(self._manifest_path.read_text(encoding="utf-8"))
            files = doc["files"]
            self._result_files = {str(k) for k in doc.get("results", [])}
            return {str(k): str(v) for k, v in files.items()}
        except (ValueError, KeyError, TypeError, AttributeError):
            raise OutputError(
                "evplan's manifest in this folder is unreadable; remove it (and the files "
                "you no longer need) or choose another output folder",
                source=str(self._manifest_path),
            ) from None

    def _is_owned(self, name: str) -> bool:
        path = self.dir / name
        return name in self._owned and path.is_file() and _sha256(path) == self._owned[name]

    def _check(self, name: str) -> None:
        path = self.dir / name
        if Path(name).is_absolute() or ".." in Path(name).parts:
            raise OutputError(f"output name {name!r} must stay inside the folder")
        for parent in list(Path(name).parents)[:-1]:
            p = self.dir / parent
            if p.exists() and not p.is_dir():
                raise OutputError(
                    f"evplan must write {name} here but {parent} is a file that evplan did "
                    "not write; move it away or choose another output folder",
                    source=str(p),
                )
        if not path.exists() and not path.is_symlink():
            return
        if path.is_dir() or path.is_symlink():
            raise OutputError(
                f"evplan must write {name} here, but that path is a "
                f"{'folder' if path.is_dir() else 'symbolic link'}; move it away or choose "
                "another --out",
                source=str(path),
            )
        if name not in self._owned:
            raise OutputError(
                "this file was not written by evplan and evplan must write a file of this "
                "name here; move it away or choose another output folder",
                source=str(path),
            )
        if not self._is_owned(name):
            raise OutputError(
                "this file was changed since evplan wrote it; move it away (or delete it) "
                "or choose another output folder",
                source=str(path),
            )

    def owns(self, name: str) -> bool:
        """Whether ``name`` is in the folder as evplan wrote it (listed and unchanged)."""
        return self._is_owned(name)

    def holds(self, name: str, data: str | bytes) -> bool:
        """Whether the folder already holds exactly ``data`` as evplan's file ``name``."""
        raw = data.encode("utf-8") if isinstance(data, str) else data
        path = self.dir / name
        return self._is_owned(name) and _sha256(path) == hashlib.sha256(raw).hexdigest()

    # -------------------------------------------------------------- writing
    def path(self, name: str) -> Path:
        """A staging path to write ``name`` to (for writers that take a path, e.g. PDFs)."""
        if name not in self.names:
            raise OutputError(f"internal: {name!r} was not declared for this output set")
        if name not in self._staged:
            final = self.dir / name
            missing = [q for q in [final.parent, *final.parent.parents] if not q.exists()]
            try:
                final.parent.mkdir(parents=True, exist_ok=True)
            except RecursionError:
                raise OutputError(
                    "the folder is nested too deeply", source=str(final.parent)
                ) from None
            except OSError as exc:
                raise OutputError(
                    f"cannot create the folder ({exc.strerror or exc})", source=str(final.parent)
                ) from None
            self._created += missing
            try:
                fd, tmp = tempfile.mkstemp(
                    dir=final.parent, prefix=f".{final.name}.", suffix=".tmp" + final.suffix
                )
            except OSError as exc:
                raise OutputError(
                    f"cannot create a file here ({exc.strerror or exc})", source=str(final)
                ) from None
            os.close(fd)
            self._staged[name] = Path(tmp)
        return self._staged[name]

    def write(self, name: str, data: str | bytes) -> None:
        """Stage ``data`` (text is written as UTF-8) as file ``name``."""
        try:
            with open(self.path(name), "wb") as fh:
                fh.write(data.encode("utf-8") if isinstance(data, str) else data)
        except OSError as exc:  # a full disk, a quota: nothing of this set is kept
            raise OutputError(
                f"cannot write {name} ({exc.strerror or exc}); nothing was written",
                source=str(self.dir),
            ) from None

    def commit(self) -> list[Path]:
        """Move the staged files into place, update the manifest, remove stale files.

        Returns the paths written, in the order they were declared.
        """
        mask = _umask()
        for name in self.names:  # still ours? (a file may have appeared meanwhile)
            if name in self._staged:
                self._check(name)
        new = {}
        for name in self.names:
            if name not in self._staged:
                continue
            tmp, final = self._staged[name], self.dir / name
            os.chmod(tmp, 0o666 & ~mask)
            os.replace(tmp, final)
            new[name] = _sha256(final)
            self.written.append(final)
        self._staged.clear()
        # files of an earlier set that this run did not write, evplan's and unchanged: the
        # declared ones, and every file of an earlier result set when this is one, are
        # stale and removed (the folder holds one run's results); single files are kept
        keep, results = {}, set(self._result_files) - set(new)
        self.removed = []
        for name, digest in self._owned.items():
            path = self.dir / name
            if name in new or not path.is_file() or _sha256(path) != digest:
                results.discard(name)
                continue
            if name in self.names or (self.results and name in self._result_files):
                path.unlink()
                self.removed.append(name)
                results.discard(name)
                parent = path.parent
                while parent != self.dir and parent.is_dir() and not any(parent.iterdir()):
                    parent.rmdir()
                    parent = parent.parent
            else:
                keep[name] = digest  # a single file, or an earlier set's: left, still listed
        new = {**keep, **new}
        if self.results:
            results |= {n for n in new if n not in keep}
        else:
            results = {n for n in results if n in keep}
        if not new and not self._manifest_path.exists():
            return self.written
        self.dir.mkdir(parents=True, exist_ok=True)
        doc = {"written_by": "evplan", "files": new, "results": sorted(results)}
        atomic_write(self._manifest_path, to_json(doc))
        return self.written

    def abort(self) -> None:
        """Discard everything staged; the folder keeps its previous set."""
        for tmp in self._staged.values():
            tmp.unlink(missing_ok=True)
        self._staged.clear()
        deepest_first = sorted(set(self._created), key=lambda d: len(d.parts), reverse=True)
        for d in deepest_first:  # the folders this set created, if still empty
            if d.is_dir() and not any(d.iterdir()):
                d.rmdir()
        self._created.clear()

    def __enter__(self) -> OutputSet:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()
            return
        try:
            self.commit()
        except OSError as exc:  # e.g. the disk filled while moving into place
            self.abort()
            raise OutputError(
                f"cannot move the results into place ({exc.strerror or exc})",
                source=str(self.dir),
            ) from None

    def describe(self) -> str:
        """``wrote a, b and c`` for the files committed (paths relative to the folder), and
        what of an earlier run was removed."""
        rel = [str(p.relative_to(self.dir)) for p in self.written]
        text = (
            f"wrote into {self.dir}/: " + ", ".join(rel)
            if rel
            else f"wrote nothing into {self.dir}"
        )
        removed = getattr(self, "removed", [])
        if removed:
            text += f"; removed the earlier run's {', '.join(removed)}"
        return text
