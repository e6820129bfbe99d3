"""Where commands write: checked before any work, written whole or not at all, never over a user's files.

Every command that writes a folder (``edrm run``, ``montecarlo``, ``compare``, and the commands to come) or
one file (``edrm bench --json``) goes through :class:`OutputFolder` or :class:`OutputFile`:

1. The location is checked before any work starts: an empty value, an existing file where a folder is
   wanted (or a folder where a file is wanted), a path below a regular file, or a parent folder edrm cannot
   write are :class:`~edrm.errors.ConfigError` naming the option, the value and what is allowed.
2. A lock (``fcntl.flock`` on ``.<name>.edrm-lock`` beside the output) keeps a second edrm process from
   writing the same output at the same time: it is refused at once. The kernel drops the lock when its
   process ends, so a killed run never blocks a later one.
3. Results are written into a temporary folder (or file) beside the output, on the same file system, and
   moved into place in one rename when complete: a reader never sees a half-written set, and a rerun with
   other options leaves no file of an earlier run behind.
4. A folder edrm wrote carries a manifest (:data:`MANIFEST_NAME`: command, arguments, version, time, files).
   An existing folder is replaced only when it is empty or when every file in it is listed in its manifest;
   a folder holding anything else (a user's project, or an edrm folder the user added a file to) is refused.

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
from abc import ABC, abstractmethod
from pathlib import Path
from types import TracebackType
from typing import Any, Self

from edrm.errors import ConfigError

__all__ = ["MANIFEST_NAME", "OutputFile", "OutputFolder", "foreign_files"]

#: The manifest edrm writes into every output folder.
MANIFEST_NAME = ".edrm-manifest.json"
_LOCK_SUFFIX = ".edrm-lock"
_TEMPORARY_MARK = ".edrm-tmp-"
_OLD_MARK = ".edrm-old-"
_SHOWN_FOREIGN = 5  # files named in a refusal; the rest are counted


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


def foreign_files(folder: Path) -> list[str]:
    """Files in ``folder`` that edrm did not write: not listed in its manifest, relative paths, sorted.

    An absent or empty folder (or one holding only empty folders) has none; a folder without a valid
    manifest has all its files foreign. Symbolic links and special files count as files. A sub-folder
    with a valid manifest of its own (``edrm animate``'s ``animation/`` in a run folder) is edrm's too: the
    files its manifest lists, and the manifest, are not foreign; anything else in it is.
    """
    if not folder.is_dir():
        return []
    present: list[str] = []
    listed: set[str] = set()
    for root, directories, files in os.walk(folder):
        directories.sort()
        relative = Path(root).relative_to(folder)
        present += [(relative / name).as_posix() for name in sorted(files)]
        # a symlink to a folder is not walked into by os.walk but is still something edrm did not write
        present += [(relative / name).as_posix() for name in directories if (Path(root) / name).is_symlink()]
        if MANIFEST_NAME in files:  # this folder's own manifest (the top folder's, or a sub-folder's)
            with contextlib.suppress(OSError, ValueError, TypeError, AttributeError):
                manifest = json.loads((Path(root) / MANIFEST_NAME).read_text(encoding="utf-8"))
                listed |= {(relative / str(name)).as_posix() for name in [*manifest["files"], MANIFEST_NAME]}
    return [name for name in present if name not in listed]


def _refuse_foreign(option: str, text: str, folder: Path, foreign: list[str]) -> ConfigError:
    shown = ", ".join(foreign[:_SHOWN_FOREIGN])
    more = f" and {len(foreign) - _SHOWN_FOREIGN} more" if len(foreign) > _SHOWN_FOREIGN else ""
    return ConfigError(
        f"{option}: {text!r} is not allowed: the folder {folder} holds files edrm did not write ({shown}{more}); "
        f"edrm replaces only an empty folder or one it wrote itself (listed in its {MANIFEST_NAME}): choose "
        "another folder, or move those files away"
    )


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
                os.write(fd, f"{os.getpid()}\n".encode())
                return True
            os.close(fd)  # the holder released and removed it between our open and flock: try again

    def release(self) -> None:
        if self._fd is None:
            return
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)
        os.close(self._fd)  # closing drops the flock
        self._fd = None


class _Output(ABC):
    """What :class:`OutputFolder` and :class:`OutputFile` share: the checks, the lock, the cleanup.

    A subclass says what a valid target is (:meth:`_check_target`), prepares its parent folder and
    names its temporary output; entering checks, locks and creates that, leaving removes what was not
    committed and releases the lock.
    """

    _kind = "output"

    def __init__(self, value: str | os.PathLike[str], *, option: str) -> None:
        self.option = option
        self.text = os.fspath(value)
        self.target = _resolve(value, option, self._kind)
        _check_ancestors(self.target, option, self.text)
        self.parent = self.target.parent
        self._lock = _Lock(self.parent / f".{self.target.name}{_LOCK_SUFFIX}")
        self._temporary: Path | None = None
        self.committed = False

    @abstractmethod
    def _check_target(self) -> None:
        """Raise ConfigError if the target cannot be written (called before and again under the lock)."""

    @abstractmethod
    def _prepare_parent(self) -> None:
        """Make sure the parent folder exists where the kind of output allows creating it."""

    @abstractmethod
    def _create_temporary(self) -> Path:
        """The temporary output beside the target (created, for a folder)."""

    def __enter__(self) -> Self:
        self._check_target()  # before touching anything
        self._prepare_parent()
        try:
            locked = self._lock.acquire()
        except OSError as error:
            raise _cannot_write(
                self.option, self.text, self.parent, error,
                f"edrm writes the {self._kind} beside itself and moves it into place, so its parent folder "
                "must be writable",
            ) from None  # fmt: skip
        if not locked:
            raise ConfigError(
                f"{self.option}: {self.text!r} is in use: another edrm command is writing {self.target} now "
                f"(lock {self._lock.path}); wait for it to finish or choose another {self._kind}"
            )
        try:
            self._check_target()  # again, now that no other edrm process can change it
            self._remove_leftovers()
            self._temporary = self._create_temporary()
        except BaseException:
            self._lock.release()
            raise
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, traceback: TracebackType | None
    ) -> None:
        try:
            if not self.committed and self._temporary is not None:
                self._discard(self._temporary)
        finally:
            self._lock.release()

    def _remove_leftovers(self) -> None:
        """Temporary outputs of a run that was killed (the lock is held, so no live run owns them)."""
        for mark in (_TEMPORARY_MARK, _OLD_MARK):
            for leftover in self.parent.glob(f".{glob.escape(self.target.name)}{mark}*"):
                self._discard(leftover)

    @staticmethod
    def _discard(path: Path) -> None:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            with contextlib.suppress(FileNotFoundError):
                path.unlink()

    def _temporary_name(self, mark: str) -> Path:
        return self.parent / f".{self.target.name}{mark}{os.getpid()}-{secrets.token_hex(4)}"


class OutputFolder(_Output):
    """An output folder, written whole or not at all (a context manager).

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

    Examples
    --------
    Not run as a doctest (skipped): it writes the folder ``out/run`` in the current folder.

    >>> with OutputFolder("out/run", option="--out", command="edrm run") as output:  # doctest: +SKIP
    ...     _ = (output.path / "metrics.json").write_text("{}")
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

    @property
    def path(self) -> Path:
        """The temporary folder to write into (inside the ``with`` block, until :meth:`commit`)."""
        if self._temporary is None or self.committed:
            raise RuntimeError("OutputFolder.path is only available inside the with block, before commit()")
        return self._temporary

    def _check_target(self) -> None:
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

    def _create_temporary(self) -> Path:
        temporary = self._temporary_name(_TEMPORARY_MARK)
        try:
            temporary.mkdir()  # with the user's umask (tempfile.mkdtemp would make it private, 0o700)
        except OSError as error:
            detail = "a writable parent folder is required"
            raise _cannot_write(self.option, self.text, self.parent, error, detail) from None
        return temporary

    def commit(self) -> list[str]:
        """Write the manifest and move the folder into place, replacing an earlier edrm folder there.

        Returns
        -------
        list of str
            The files written (relative paths, sorted), as listed in the manifest.

        Raises
        ------
        ConfigError
            If files edrm did not write appeared in the target during the run; the results are then moved
            to ``<target>.edrm-results-<pid>-<random>`` beside it, which the message names.
        """
        temporary = self.path
        files = sorted(
            (Path(root) / name).relative_to(temporary).as_posix()
            for root, _, names in os.walk(temporary)
            for name in names
        )
        manifest = {
            "command": self.command,
            "arguments": self.arguments,
            "edrm_version": _version(),
            "written_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "files": files,
        }
        (temporary / MANIFEST_NAME).write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
        replaced_by_a_file = self.target.exists() and not self.target.is_dir()
        foreign = [self.target.name] if replaced_by_a_file else foreign_files(self.target)
        if foreign:  # a user added files while we ran: keep both, under a name no later run cleans up
            kept = self.parent / f"{self.target.name}.edrm-results-{os.getpid()}-{secrets.token_hex(4)}"
            os.rename(temporary, kept)
            self.committed = True
            error = _refuse_foreign(self.option, self.text, self.target, foreign)
            raise ConfigError(f"{error}; this run's results are in {kept}") from None
        if self.target.is_dir() and any(self.target.iterdir()):
            # rename() cannot replace a non-empty folder: move the old one aside first, then drop it
            old = self._temporary_name(_OLD_MARK)
            os.rename(self.target, old)
            os.rename(temporary, self.target)
            self._discard(old)
        else:
            os.rename(temporary, self.target)  # also replaces an existing empty folder
        self.committed = True
        return files


class OutputFile(_Output):
    """One output file (``edrm bench --json FILE``), written whole or not at all (a context manager).

    The parent folder must exist; an existing folder named like the file is refused, and with ``new=True``
    an existing file too (a file the user may have edited: ``edrm scenario new --out``). Write with
    :meth:`write_text`, which replaces the file in one rename.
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

    def _create_temporary(self) -> Path:
        return self._temporary_name(_TEMPORARY_MARK)  # created by write_text

    def write_text(self, text: str) -> None:
        """Write ``text`` (UTF-8) to a temporary file beside the target and rename it into place."""
        if self._temporary is None or self.committed:
            raise RuntimeError("OutputFile.write_text is only available inside the with block, once")
        with open(self._temporary, "x", encoding="utf-8") as handle:
            handle.write(text)
        if self.new:  # a link, never a replacement: a file that appeared meanwhile is kept (FileExistsError)
            os.link(self._temporary, self.target)
            os.unlink(self._temporary)
        else:
            os.replace(self._temporary, self.target)
        self.committed = True


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("edrm")
    except PackageNotFoundError:  # running from a source tree without an install
        return "unknown"
