"""Where commands write: checked before any work, each file in place once whole, never over a user's files.

Every command that writes a folder (``edrm run``, ``montecarlo``, ``compare``, ``tune``, ``animate``) or one
file (``edrm bench --json``) goes through :class:`OutputFolder` or :class:`OutputFile`:

1. The location is checked before any work starts: an empty value, an existing file where a folder is
   wanted (or a folder where a file is wanted), a path below a regular file, or a parent folder edrm cannot
   write are :class:`~edrm.errors.ConfigError` naming the option, the value and what is allowed.
2. A lock (``fcntl.flock`` on ``.<name>.edrm-lock`` beside the output) keeps a second edrm process from
   writing the same output at the same time: it is refused at once. The kernel drops the lock when its
   process ends, so a killed run never blocks a later one.
3. Each file is written to a temporary file beside its final name (``.edrm-part-*``) and moved there with
   :func:`os.replace` the moment it is complete, so a file under its final name is always whole and a run
   that is killed (SIGKILL, a full disk, the OOM killer) keeps every file it finished. Before the first new
   file lands, the files of the earlier edrm run in the folder (those its manifests list) are removed, so a
   rerun with other options leaves none of them mixed in; nothing is touched when a run writes no file.
4. A folder edrm writes carries a manifest (:data:`MANIFEST_NAME`: command, arguments, version, time,
   ``complete``, files), rewritten (atomically) before each file lands: it lists every file the run has put
   in place, so the folder stays edrm's own whatever the moment it stops. ``"complete": false`` while the
   command writes and after one that stopped while writing (killed, Ctrl-C, a full disk);
   ``"complete": true`` once the command has written every file it means to write for the outcome it
   reports. An existing folder is reused only when it is empty or every file in it is listed in its
   manifest; a folder holding anything else (a user's project, or an edrm folder the user added a file to)
   is refused.
5. Leftovers of a killed command -- its half-written ``.edrm-part-*`` files and ``.edrm-staging-*`` folders
   in the output, and the ``.<name>.edrm-tmp-*`` and ``.<name>.edrm-old-*`` folders of edrm versions that
   wrote beside the output -- are never deleted: they are moved, under the lock, into a visible folder
   ``<name>.edrm-leftovers-<UTC time>`` beside the output and reported (:func:`report`), naming what they hold.
6. An :class:`OSError` while writing (a full disk, a quota, a file-size limit) is an :class:`OutputWriteError`
   naming the file that could not be written, the reason and the files that were written.

This module imports only the standard library and :mod:`edrm.errors`, so that checking an output location
costs nothing before the heavy work.
"""

from __future__ import annotations

import contextlib
import datetime
import errno
import glob
import json
import os
import secrets
import shutil
import sys
from abc import ABC, abstractmethod
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import Any, Self

from edrm.errors import ConfigError, EdrmError

__all__ = [
    "MANIFEST_NAME",
    "OutputFile",
    "OutputFolder",
    "OutputWriteError",
    "WriteInterrupted",
    "foreign_files",
    "report",
]

#: The manifest edrm writes into every output folder.
MANIFEST_NAME = ".edrm-manifest.json"
_LOCK_SUFFIX = ".edrm-lock"
_PART_MARK = ".edrm-part-"  # a file being written, beside its final name (prefix: the name keeps its extension)
_STAGING_MARK = ".edrm-staging-"  # a folder a writer that takes a folder (the figures) writes into
_LEFTOVER_MARKS = (_PART_MARK, _STAGING_MARK)  # inside an output
_OLD_SCHEME_MARKS = (".edrm-tmp-", ".edrm-old-")  # beside an output: edrm up to 0.x wrote whole folders there
_LEFTOVERS_MARK = ".edrm-leftovers-"
_SHOWN_FOREIGN = 5  # files named in a refusal; the rest are counted
_SHOWN_LEFTOVER = 4  # files named in a leftover's report


class OutputWriteError(EdrmError, OSError):
    """An output file could not be written (a full disk, a quota, a file-size limit, a vanished folder).

    The message names the file, the reason and what was written before; ``errno`` is the system's.
    """

    def __str__(self) -> str:
        return self.strerror or super().__str__()  # the message alone, without OSError's "[Errno 28]"


class WriteInterrupted(KeyboardInterrupt):
    """Ctrl-C (or SIGTERM) while an output was being written; the message says what was written."""


def report(message: str) -> None:
    """Print a warning about an output (a leftover moved aside) on stderr; the CLI may replace this function."""
    print(f"warning: {message}", file=sys.stderr, flush=True)


def _resolve(value: str | os.PathLike[str], option: str, kind: str) -> Path:
    """The absolute, symlink-resolved path of an option's value; refuses an empty value and the root."""
    text = os.fspath(value)
    if not text.strip():
        raise ConfigError(f"{option}: {text!r} is not allowed; a {kind} path is required (e.g. {option} out/run)")
    path = Path(text).expanduser().resolve()
    if not path.name:
        raise ConfigError(f"{option}: {text!r} is not allowed; a {kind} below the file-system root is required")
    return path


def _check_ancestors(path: Path, option: str, text: str) -> None:
    """Refuse a path below something that is not a folder (``/etc/passwd/out``)."""
    for ancestor in path.parents:
        if ancestor.exists():
            if not ancestor.is_dir():
                raise ConfigError(
                    f"{option}: {text!r} is not allowed: {ancestor} is a file, not a folder; a path whose "
                    "parents are folders is required"
                )
            return


def _cannot_write(option: str, text: str, where: Path, error: OSError, detail: str) -> ConfigError:
    reason = error.strerror or str(error)
    return ConfigError(f"{option}: {text!r} is not allowed: cannot write in {where} ({reason}); {detail}")


def _is_leftover_name(name: str) -> bool:
    return name.startswith(_LEFTOVER_MARKS)


def _is_lock_name(name: str) -> bool:
    return name.startswith(".") and name.endswith(_LOCK_SUFFIX)


def _walk(folder: Path) -> Iterator[tuple[Path, Path, list[str], list[str]]]:
    """``os.walk`` of ``folder`` (sorted, not into leftovers): (folder, relative path, folders, files)."""
    for root, directories, files in os.walk(folder):
        directories[:] = sorted(d for d in directories if not _is_leftover_name(d))
        yield Path(root), Path(root).relative_to(folder), directories, sorted(files)


def _listed_files(folder: Path) -> tuple[list[str], set[str]]:
    """The files present in ``folder`` (relative, sorted; no lock or leftover) and those its manifests list."""
    present: list[str] = []
    listed: set[str] = set()
    for root, relative, directories, files in _walk(folder):
        present += [(relative / n).as_posix() for n in files if not (_is_leftover_name(n) or _is_lock_name(n))]
        # a symlink to a folder is not walked into by os.walk but is still something edrm did not write
        present += [(relative / name).as_posix() for name in directories if (root / name).is_symlink()]
        if MANIFEST_NAME in files:  # this folder's own manifest (the top folder's, or a sub-folder's)
            with contextlib.suppress(OSError, ValueError, TypeError, AttributeError):
                manifest = json.loads((root / MANIFEST_NAME).read_text(encoding="utf-8"))
                listed |= {(relative / str(name)).as_posix() for name in [*manifest["files"], MANIFEST_NAME]}
    return present, listed


def foreign_files(folder: Path) -> list[str]:
    """Files in ``folder`` that edrm did not write: not listed in its manifest, relative paths, sorted.

    An absent or empty folder (or one holding only empty folders) has none; a folder without a valid
    manifest has all its files foreign. Symbolic links and special files count as files. A sub-folder
    with a valid manifest of its own (``edrm animate``'s ``animation/`` in a run folder) is edrm's too: the
    files its manifest lists, and the manifest, are not foreign; anything else in it is. Lock files and the
    leftovers of a killed edrm command (``.edrm-part-*``, ``.edrm-staging-*``) are edrm's and not counted.
    """
    if not folder.is_dir():
        return []
    present, listed = _listed_files(folder)
    return [name for name in present if name not in listed]


def _refuse_foreign(
    option: str, text: str, folder: Path, foreign: list[str], *, what: str = "edrm did not write", allowed: str = ""
) -> ConfigError:
    """The refusal of a folder holding ``foreign`` files (the first few named); ``allowed`` says what may be used."""
    shown = ", ".join(foreign[:_SHOWN_FOREIGN])
    more = f" and {len(foreign) - _SHOWN_FOREIGN} more" if len(foreign) > _SHOWN_FOREIGN else ""
    allowed = allowed or f"edrm replaces only an empty folder or one it wrote itself (listed in its {MANIFEST_NAME})"
    return ConfigError(
        f"{option}: {text!r} is not allowed: the folder {folder} holds files {what} ({shown}{more}); {allowed}: "
        "choose another folder, or move those files away"
    )


def present_files(folder: Path) -> list[str]:
    """Every file in ``folder`` (relative paths, sorted), manifests included; no lock file or leftover."""
    return _listed_files(folder)[0] if folder.is_dir() else []


def _size_text(size: int) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if size >= scale:
            return f"{size / scale:.3g} {unit}"
    return f"{size} bytes"


def _describe(path: Path) -> str:
    """What a leftover holds: "a folder of 2 files (2.4 GB): metrics.json, timeseries.csv", or a file's size."""
    if path.is_dir() and not path.is_symlink():
        files = sorted(
            (Path(root) / name).relative_to(path).as_posix() for root, _, names in os.walk(path) for name in names
        )
        size = sum((path / name).lstat().st_size for name in files)
        shown = ", ".join(files[:_SHOWN_LEFTOVER]) + (f" and {len(files) - _SHOWN_LEFTOVER} more" if len(files) >
                                                       _SHOWN_LEFTOVER else "")  # fmt: skip
        count = f"{len(files)} file{'' if len(files) == 1 else 's'}"
        return f"a folder of {count} ({_size_text(size)}){': ' + shown if files else ''}"
    return f"a half-written file ({_size_text(path.lstat().st_size)})"


def _utc_now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


class _Lock:
    """An exclusive, non-blocking ``flock`` on a lock file, removed again on release.

    The file is unlinked while the lock is held and a locker checks that the file it locked is still the
    one at the path, so that two processes can never both hold "the" lock of one output.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fd: int | None = None

    def acquire(self) -> bool:
        """Take the lock; False if another process holds it. OSError if the file cannot be created."""
        import fcntl

        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as error:
                os.close(fd)
                if error.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    return False
                raise
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self._fd = fd
                os.ftruncate(fd, 0)
                with contextlib.suppress(OSError):  # the pid is for a curious reader only; a full disk may refuse
                    os.write(fd, f"{os.getpid()}\n".encode())
                return True
            os.close(fd)  # the holder released and removed it between our open and flock: try again

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        if self._fd is None:
            return
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)
        os.close(self._fd)  # closing drops the flock
        self._fd = None


class _Output(ABC):
    """What :class:`OutputFolder` and :class:`OutputFile` share: the checks, the lock, the leftovers.

    A subclass says what a valid target is (:meth:`_check_target`), prepares its parent folder and lists
    the leftovers of killed commands it owns (:meth:`_leftovers`); entering checks, locks and moves those
    aside, leaving removes this process's own unfinished temporary files and releases the lock.
    """

    _kind = "output"

    def __init__(self, value: str | os.PathLike[str], *, option: str) -> None:
        self.option = option
        self.text = os.fspath(value)
        self.target = _resolve(value, option, self._kind)
        _check_ancestors(self.target, option, self.text)
        self.parent = self.target.parent
        self._lock = _Lock(self.parent / f".{self.target.name}{_LOCK_SUFFIX}")
        self._temporaries: set[Path] = set()  # this process's unfinished files and staging folders
        self.leftovers: dict[Path, Path] = {}  # leftover found: where it was moved (itself if it could not be)
        self.committed = False  # the output is complete (commit(), write_text())

    @abstractmethod
    def _check_target(self) -> None:
        """Raise ConfigError if the target cannot be written (called before and again under the lock)."""

    @abstractmethod
    def _prepare_parent(self) -> None:
        """Make sure the parent folder exists where the kind of output allows creating it."""

    def _leftovers(self) -> list[Path]:
        """The leftovers of killed edrm commands that belong to this output (the lock is held)."""
        name = glob.escape(self.target.name)
        return sorted(p for mark in (*_OLD_SCHEME_MARKS, _PART_MARK) for p in self.parent.glob(f".{name}{mark}*"))

    def __enter__(self) -> Self:
        self._check_target()  # before touching anything
        self._prepare_parent()
        try:
            locked = self._lock.acquire()
        except OSError as error:
            raise _cannot_write(
                self.option, self.text, self.parent, error,
                f"edrm locks the {self._kind} with a file beside it, so its parent folder must be writable",
            ) from None  # fmt: skip
        if not locked:
            raise ConfigError(
                f"{self.option}: {self.text!r} is in use: another edrm command is writing {self.target} now "
                f"(lock {self._lock.path}); wait for it to finish or choose another {self._kind}"
            )
        try:
            self._check_target()  # again, now that no other edrm process can change it
            self._move_leftovers_aside()
        except BaseException:
            self._lock.release()
            raise
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, traceback: TracebackType | None
    ) -> None:
        try:
            for temporary in self._temporaries:  # this process's own unfinished files: no result, no leftover
                if temporary.is_dir() and not temporary.is_symlink():
                    shutil.rmtree(temporary, ignore_errors=True)
                else:
                    with contextlib.suppress(OSError):
                        temporary.unlink()
            self._temporaries.clear()
            self._tidy()
        finally:
            self._lock.release()
        if isinstance(error, OSError) and not isinstance(error, OutputWriteError) and self._handed_out():
            raise self._write_error(error, None) from error  # a writer handed our folder failed (Pillow, ffmpeg)
        started = self._writing_started() and not self.committed
        if isinstance(error, KeyboardInterrupt) and not isinstance(error, WriteInterrupted) and started:
            raise WriteInterrupted(f"interrupted while writing {self.target}; {self._written_text()}") from error

    def _writing_started(self) -> bool:
        return False

    def _tidy(self) -> None:
        """After this process's temporaries are gone: remove what it created for them when nothing landed."""
        return None  # a file's parent folder is never created

    def _handed_out(self) -> bool:
        """Whether a temporary folder was handed to a writer edrm does not control (:attr:`OutputFolder.path`)."""
        return False

    def _written_text(self) -> str:
        return f"nothing was written to {self.target}"

    def _write_error(self, error: OSError, name: str | None) -> OutputWriteError:
        """``error`` as an OutputWriteError naming the file (``name`` in a folder), why, and what was written."""
        reason = error.strerror or str(error)
        subject = self.target / name if name else f"in {self.target}" if self._kind == "folder" else self.target
        filename = f" ({error.filename})" if error.filename and not name else ""
        return OutputWriteError(error.errno or errno.EIO, f"cannot write {subject}: {reason}{filename}; "
                                f"{self._written_text()}")  # fmt: skip

    def _move_leftovers_aside(self) -> None:
        """Move each leftover into ``<name>.edrm-leftovers-<time>`` beside the output and report it."""
        found = self._leftovers()
        if not found:
            return
        stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%SZ")
        aside = self.parent / f"{self.target.name}{_LEFTOVERS_MARK}{stamp}"
        while aside.exists():
            aside = aside.with_name(f"{self.target.name}{_LEFTOVERS_MARK}{stamp}-{secrets.token_hex(2)}")
        for leftover in found:
            try:
                what = _describe(leftover)
            except OSError:  # it changed while we looked: say nothing about what it holds
                what = "contents unknown"
            relative = leftover.relative_to(self.target if leftover.is_relative_to(self.target) else self.parent)
            destination = aside / relative.parent / relative.name.lstrip(".")
            try:
                destination.parent.mkdir(parents=True, exist_ok=True)
                os.rename(leftover, destination)
            except OSError as error:
                self.leftovers[leftover] = leftover
                report(
                    f"{leftover} was left by an edrm command that was killed while writing {self.target} ({what}); "
                    f"it could not be moved aside ({error.strerror or error}) and stays where it is: edrm never "
                    "deletes such leftovers, look at it and remove it yourself"
                )
                continue
            self.leftovers[leftover] = destination
            report(
                f"{leftover} was left by an edrm command that was killed while writing {self.target} ({what}); "
                f"moved to {destination}: edrm never deletes such leftovers, look at it and remove it yourself"
            )

    def _temporary_name(self, folder: Path, name: str, mark: str = _PART_MARK) -> Path:
        # the mark first, so that the name keeps its extension (matplotlib's savefig reads the format from it)
        path = folder / f"{mark}{os.getpid()}-{secrets.token_hex(4)}-{name}"
        self._temporaries.add(path)
        return path


class OutputFolder(_Output):
    """An output folder whose files are put in place one by one, as each is complete (a context manager).

    Parameters
    ----------
    value : str or path-like
        The folder as the user gave it (``--out``); created with its parents if missing.
    option : str
        The option's name for messages, e.g. ``"--out"``.
    command : str
        The command, recorded in the manifest (e.g. ``"edrm run"``).
    arguments : dict, optional
        The command's arguments (JSON-serialisable), recorded in the manifest.

    Raises
    ------
    ConfigError
        On construction for an empty value, the root or a path below a file; on entering for an existing
        file, an unwritable location, a folder holding files edrm did not write, or a folder another edrm
        process is writing.
    OutputWriteError
        From the writing methods when a file cannot be written (the disk is full, say).

    Examples
    --------
    Not run as a doctest (skipped): it writes the folder ``out/run`` in the current folder.

    >>> with OutputFolder("out/run", option="--out", command="edrm run") as output:  # doctest: +SKIP
    ...     output.write_text("metrics.json", "{}")
    ...     output.commit()
    ['metrics.json']
    >>> sorted(path.name for path in Path("out/run").iterdir())  # doctest: +SKIP
    ['.edrm-manifest.json', 'metrics.json']
    """

    _kind = "folder"

    def __init__(
        self, value: str | os.PathLike[str], *, option: str, command: str, arguments: dict[str, Any] | None = None
    ) -> None:
        super().__init__(value, option=option)
        self.command = command
        self.arguments = dict(arguments or {})
        self.files: list[str] = []  # in place, in the order they landed
        self._manifest: dict[str, Any] | None = None  # None until the first file (the earlier run is still there)
        self._existed = True  # whether the folder existed when the command began (set on entering)
        self._staging: Path | None = None

    def _check_target(self) -> None:
        self._existed = self.target.exists()
        if self.target.exists() and not self.target.is_dir():
            raise ConfigError(
                f"{self.option}: {self.text!r} is not allowed: {self.target} is an existing file; a folder is "
                "required (a new one, an empty one, or one edrm wrote before)"
            )
        foreign = foreign_files(self.target)
        if foreign:
            raise _refuse_foreign(self.option, self.text, self.target, foreign)

    def _prepare_parent(self) -> None:
        try:
            self.parent.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            nearest = next((a for a in self.parent.parents if a.exists()), self.parent)
            detail = "a folder edrm can create is required"
            raise _cannot_write(self.option, self.text, nearest, error, detail) from None

    def _leftovers(self) -> list[Path]:
        inside: list[Path] = []
        if self.target.is_dir():
            for root, _, _, _ in _walk(self.target):
                inside += [root / name for name in sorted(os.listdir(root)) if _is_leftover_name(name)]
        return super()._leftovers() + inside

    def _writing_started(self) -> bool:
        return self._manifest is not None or self._staging is not None

    def _handed_out(self) -> bool:
        return self._staging is not None

    def _tidy(self) -> None:
        if self._manifest is None and not self._existed:  # nothing landed: the folder it made for its temporaries
            for root, _, _, _ in reversed(list(_walk(self.target)) if self.target.is_dir() else []):
                with contextlib.suppress(OSError):
                    root.rmdir()  # only empty ones

    def _written_text(self) -> str:
        if not self.files:
            return f"nothing was written to {self.target}"
        complete = "true" if self.committed else "false"
        return (
            f"written to {self.target}: {', '.join(self.files)} (its {MANIFEST_NAME} lists them, with "
            f'"complete": {complete})'
        )

    # -- writing -----------------------------------------------------------------------------------------------------
    def _start(self) -> None:
        """Before the first file: remove the earlier edrm run's files, write a manifest with no files."""
        if self._manifest is not None:
            return
        if self.committed:
            raise RuntimeError("OutputFolder: nothing can be written after commit()")
        try:
            self.target.mkdir(exist_ok=True)
            present, listed = _listed_files(self.target)
            # only the files an earlier edrm run wrote (a user's file added meanwhile stays, reported at commit);
            # the manifests last, the top one replaced, so that a kill in between leaves a folder still edrm's
            earlier = [name for name in present if name in listed]
            for name in sorted(earlier, key=lambda name: (Path(name).name == MANIFEST_NAME, -name.count("/"))):
                if name != MANIFEST_NAME:
                    (self.target / name).unlink()
            for root, _, _, _ in reversed(list(_walk(self.target))):  # folders that are now empty
                if root != self.target and not os.listdir(root):
                    root.rmdir()
            self._manifest = {
                "command": self.command, "arguments": self.arguments, "edrm_version": _version(),
                "written_utc": _utc_now(), "complete": False, "files": [],
            }  # fmt: skip
            self._write_manifest()
        except OSError as error:
            raise self._write_error(error, MANIFEST_NAME) from error

    def _write_manifest(self) -> None:
        assert self._manifest is not None
        self._manifest["files"] = sorted(self.files)
        temporary = self._temporary_name(self.target, MANIFEST_NAME)
        try:
            with open(temporary, "x", encoding="utf-8") as handle:
                handle.write(json.dumps(self._manifest, indent=2) + "\n")
            os.replace(temporary, self.target / MANIFEST_NAME)
        finally:
            self._temporaries.discard(temporary)
            with contextlib.suppress(FileNotFoundError):
                temporary.unlink()

    def _land(self, temporary: Path, name: str) -> None:
        """List ``name`` in the manifest, then move ``temporary`` to it (a kill in between lists a missing file)."""
        self._start()  # the earlier run's files go when the first new one is whole
        listed = name not in self.files
        try:
            if listed:
                self.files.append(name)
                self._write_manifest()
            _put_in_place(temporary, self.target / name)
        except OSError as error:
            if listed:  # not in place: not written (a manifest that still lists it names a missing file, harmless)
                self.files.remove(name)
                with contextlib.suppress(OSError):
                    self._write_manifest()
            raise self._write_error(error, name) from error
        self._temporaries.discard(temporary)

    @contextlib.contextmanager
    def writing(self, name: str) -> Iterator[Path]:
        """A temporary path beside ``name`` (relative to the folder) to write; put in place on leaving the block.

        Raises
        ------
        OutputWriteError
            If writing or moving it fails with an :class:`OSError`; the temporary file is removed.
        """
        temporary: Path | None = None
        try:
            folder = (self.target / name).parent
            folder.mkdir(parents=True, exist_ok=True)
            temporary = self._temporary_name(folder, Path(name).name)
            yield temporary
            self._land(temporary, name)
        except OutputWriteError:
            raise
        except OSError as error:
            raise self._write_error(error, name) from error
        finally:
            if temporary is not None and temporary in self._temporaries:  # not landed: an error or Ctrl-C
                self._temporaries.discard(temporary)
                with contextlib.suppress(OSError):
                    temporary.unlink()

    def write_text(self, name: str, text: str) -> None:
        """Write ``text`` (UTF-8) as ``name`` (relative to the folder), in place once whole."""
        with self.writing(name) as path, open(path, "x", encoding="utf-8") as handle:
            handle.write(text)

    def write_json(self, name: str, value: Any) -> None:
        """Write ``value`` as indented JSON (a final newline) as ``name``."""
        self.write_text(name, json.dumps(value, indent=2) + "\n")

    @contextlib.contextmanager
    def staged(self, under: str = "") -> Iterator[Path]:
        """A temporary folder for a writer that takes a folder; its files land under ``under`` when the block ends.

        The files land together, when the writer returns (one :func:`os.replace` each); an error or Ctrl-C
        inside the block removes the temporary folder.
        """
        staging = self._temporary_name(self.target, "", _STAGING_MARK)
        try:
            self.target.mkdir(exist_ok=True)
            staging.mkdir()
            yield staging
            self._land_folder(staging, under)
        except OutputWriteError:
            raise
        except OSError as error:
            raise self._write_error(error, under or None) from error
        finally:
            self._temporaries.discard(staging)
            shutil.rmtree(staging, ignore_errors=True)

    def _land_folder(self, staging: Path, under: str) -> None:
        for root, _, _, files in _walk(staging):
            for name in files:
                relative = (Path(under) / (root / name).relative_to(staging)).as_posix()
                (self.target / relative).parent.mkdir(parents=True, exist_ok=True)
                self._land(root / name, relative)

    @property
    def path(self) -> Path:
        """A temporary folder to write into (inside the ``with`` block); its files land at :meth:`commit`.

        For a writer that must be handed a folder; :meth:`writing` puts each file in place at once instead.
        """
        if self.committed:
            raise RuntimeError("OutputFolder.path is only available inside the with block, before commit()")
        if self._staging is None:
            self._staging = self._temporary_name(self.target, "", _STAGING_MARK)
            try:
                self.target.mkdir(exist_ok=True)
                self._staging.mkdir()
            except OSError as error:
                raise self._write_error(error, None) from error
        return self._staging

    def commit(self) -> list[str]:
        """Put the files of :attr:`path` in place and mark the manifest ``"complete": true``.

        Returns
        -------
        list of str
            The files written (relative paths, sorted), as listed in the manifest.

        Raises
        ------
        OutputWriteError
            If a file or the manifest cannot be written.
        """
        try:
            if self._staging is not None:
                self._land_folder(self._staging, "")
                shutil.rmtree(self._staging, ignore_errors=True)
                self._temporaries.discard(self._staging)
                self._staging = None
            self._start()  # a command that wrote no file still leaves a complete, empty edrm folder
            assert self._manifest is not None
            self._manifest["complete"] = True
            self._write_manifest()
        except OutputWriteError:
            raise
        except OSError as error:
            raise self._write_error(error, MANIFEST_NAME) from error
        self.committed = True
        foreign = foreign_files(self.target)
        if foreign:  # a user added files while we ran: they stay, and a later run there is refused
            shown = ", ".join(foreign[:_SHOWN_FOREIGN]) + (" and more" if len(foreign) > _SHOWN_FOREIGN else "")
            report(
                f"{self.target} now also holds files edrm did not write ({shown}), added while this command ran: "
                f"they are kept; a later edrm command there is refused until they are moved away"
            )
        return sorted(self.files)


class OutputFile(_Output):
    """One output file (``edrm bench --json FILE``), replaced in one rename (a context manager).

    The parent folder must exist; an existing folder named like the file is refused, and with ``new=True``
    an existing file too (a file the user may have edited: ``edrm scenario new --out``). Write with
    :meth:`write_text`, which writes a temporary file beside the target and moves it into place.
    """

    _kind = "file"

    def __init__(self, value: str | os.PathLike[str], *, option: str, new: bool = False) -> None:
        self.new = new
        super().__init__(value, option=option)

    def _check_target(self) -> None:
        if self.new and (self.target.exists() or self.target.is_symlink()):
            raise ConfigError(
                f"{self.option}: {self.text!r} is not allowed: {self.target} exists, and edrm does not replace a file "
                "that may hold your edits; choose another file or remove it first"
            )
        if self.target.is_dir():
            raise ConfigError(
                f"{self.option}: {self.text!r} is not allowed: {self.target} is a folder; a file path is required"
            )
        if not self.parent.is_dir():
            raise ConfigError(
                f"{self.option}: {self.text!r} is not allowed: the folder {self.parent} does not exist; a file in an "
                "existing folder is required"
            )

    def _prepare_parent(self) -> None:
        pass

    def _written_text(self) -> str:
        return f"{self.target} was not written" + (" (the earlier file there is unchanged)" if self.target.exists()
                                                    else "")  # fmt: skip

    def write_text(self, text: str) -> None:
        """Write ``text`` (UTF-8) to a temporary file beside the target and move it into place.

        Raises
        ------
        OutputWriteError
            If it cannot be written (the temporary file is removed).
        """
        if self.committed or not self._lock.held:
            raise RuntimeError("OutputFile.write_text is only available inside the with block, once")
        temporary = self.parent / f".{self.target.name}{_PART_MARK}{os.getpid()}-{secrets.token_hex(4)}"
        self._temporaries.add(temporary)
        try:
            with open(temporary, "x", encoding="utf-8") as handle:
                handle.write(text)
            if self.new:  # a link, never a replacement: a file that appeared meanwhile is kept (FileExistsError)
                os.link(temporary, self.target)
            else:
                os.replace(temporary, self.target)
        except FileExistsError as error:
            if self.new:  # the file appeared while the command ran: the caller says that it is kept
                raise
            raise self._write_error(error, None) from error
        except OSError as error:
            raise self._write_error(error, None) from error
        finally:
            self._temporaries.discard(temporary)
            with contextlib.suppress(FileNotFoundError):
                temporary.unlink()
        self.committed = True


def _put_in_place(temporary: Path, final: Path) -> None:
    """Move a whole file to its final name, in one step (the one place a result lands; tests fail it here)."""
    os.replace(temporary, final)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("edrm")
    except PackageNotFoundError:  # running from a source tree without an install
        return "unknown"
