"""File safety: the one home of how gesturecli reads inputs and writes outputs.

Every writer (models, demonstrations, trajectories, tables, figures,
animations, sample data) goes through :func:`atomic_path` or
:func:`atomic_folder`; every command checks its inputs with
:func:`check_input` and its outputs with :func:`check_output` before any work.
The rules, documented in ``docs/cli.md#files``:

* An output never replaces one of the command's inputs (same device and
  inode, through links too), a folder, or a file that is not a regular file
  (device, FIFO, socket): :class:`~gesturecli.errors.UsageError` /
  :class:`~gesturecli.errors.OutputError` before the work starts.
* An output that is a symbolic link is written where the link points
  (atomically, beside the real file); the link stays.
* ``-`` as an output means standard output, for text outputs only.
* Outputs are written to hidden temporaries (``.NAME.HOSTBOOTpPID.XXXXXXXX.tmp``)
  beside their targets and renamed last; a folder a command creates is a
  hidden temporary folder until then. Inside :func:`transaction` (every
  command runs in one), all outputs of the command are renamed together at
  its end, and none is when the command fails or is interrupted: a failed
  command leaves nothing behind.
* A temporary names its writer; every writer first removes the temporaries
  of its target whose writer is dead (:func:`remove_dead_temporaries`).
  Writers of a file that :func:`locked` protects (a model with a lock file)
  hold its lock from the temporary's creation to its rename; whoever takes
  the lock removes all stale temporaries of that file (the lock proves no
  writer of it is alive).
* Inputs must be regular files (or folders where a command reads folders):
  a FIFO or a device would block or never end.

The checks are in :mod:`gesturecli.fileio_checks` and the TOML and CSV-comment
helpers in :mod:`gesturecli.fileio_text`; both are re-exported here, so
``gesturecli.fileio`` stays the one name to import.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import os
import re
import shutil
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from gesturecli.errors import OutputError
from gesturecli.fileio_checks import (  # noqa: F401 - re-exported: gesturecli.fileio is the files' one public name
    STDOUT,
    check_input,
    check_memory,
    check_output,
    check_room,
    is_stdout,
    memory_budget,
    name_max,
    real_target,
    same_file,
)
from gesturecli.fileio_text import load_toml, read_comment, safe_name  # noqa: F401 - re-exported

_TEMP_SUFFIX = ".tmp"
_TOKEN_HEX = 8


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _short_hash(text: str) -> str:
    import hashlib

    return hashlib.sha256(text.encode("utf-8", "replace")).hexdigest()[:4]


def _boot_id() -> str:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return ""


@functools.cache
def _owner_hashes() -> tuple[str, str]:
    """Who writes a temporary: the host's and the boot's hashes (``hhhh``, ``bbbb``).

    Computed at the first write, not at import (hashlib's OpenSSL costs a read-only command's
    start-up 3 ms). ``os.uname``'s node name is the host name ``socket.gethostname`` gives,
    without importing socket.
    """
    host = os.uname().nodename if hasattr(os, "uname") else __import__("socket").gethostname()
    return _short_hash(host), _short_hash(_boot_id())


#: Bytes a temporary's name adds to its target's: dots, owner (up to 19), token, kind, suffix.
_TEMP_EXTRA = 48


def _short_name(target: Path, extra: int) -> str:
    limit = name_max(target.parent if str(target.parent) else Path("."))
    return os.fsencode(target.name)[: max(1, limit - extra)].decode("utf-8", "ignore") or "x"


def temp_name(target: Path, kind: str = "") -> str:
    """A hidden temporary name beside ``target``, within the name limit.

    ``.NAME.HHHHBBBBpPID.XXXXXXXX[KIND].tmp``: the writer's host and boot hashes and process
    id (so that a later writer can tell a dead writer's temporary), then a random token.
    """
    owner = "{}{}p{}".format(*_owner_hashes(), os.getpid())
    name = _short_name(target, _TEMP_EXTRA)
    return f".{name}.{owner}.{os.urandom(_TOKEN_HEX // 2).hex()}{kind}{_TEMP_SUFFIX}"


def _temp_pattern(target: Path) -> re.Pattern:
    """Temporaries of ``target``: groups host, boot, pid."""
    name = re.escape(_short_name(target, _TEMP_EXTRA))
    return re.compile(rf"^\.{name}\.([0-9a-f]{{4}})([0-9a-f]{{4}})p(\d+)\.[0-9a-f]{{{_TOKEN_HEX}}}"
                      rf"(?:\.d|\.old)?{re.escape(_TEMP_SUFFIX)}$")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True
    return True


def _ours() -> set[Path]:
    return _TRANSACTION.temporaries() if _TRANSACTION is not None else set()


def _remove_temporaries(target: Path, stale: Callable[[re.Match], bool]) -> int:
    folder = target.parent if str(target.parent) else Path(".")
    pattern = _temp_pattern(target)
    mine = _ours()
    removed = 0
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return 0
    for entry in entries:
        match = pattern.match(entry.name)
        if match and Path(entry.path) not in mine and not entry.is_symlink() and stale(match):
            _remove(Path(entry.path))
            removed += 1
    return removed


def remove_stale_temporaries(path: str | Path) -> int:
    """Remove every temporary of ``path`` but this process's; call it holding :func:`locked`.

    Returns
    -------
    int
        Number of temporaries removed.
    """
    return _remove_temporaries(real_target(path), lambda m: int(m.group(3)) != os.getpid())


def remove_dead_temporaries(path: str | Path) -> int:
    """Remove the temporaries of ``path`` whose writer is dead: this host, another boot or a gone process.

    Every writer calls it before writing, so that ``kill -9`` leaves nothing for ever; a
    temporary of a live process, or of another host sharing the folder, is left alone.
    """

    def dead(m: re.Match) -> bool:
        host, boot, pid = m.group(1), m.group(2), int(m.group(3))
        mine, booted = _owner_hashes()
        return host == mine and pid != os.getpid() and (boot != booted or not _pid_alive(pid))

    return _remove_temporaries(real_target(path), dead)


def _fsync_folder(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


#: The operating system's error inside an HDF5 error message: "... errno = 28, error message = '...'".
_HDF5_ERRNO = re.compile(r"\berrno = (\d+)")


def _system_error(exc: BaseException) -> OSError | None:
    """The operating system's error behind a writer's failure, or None when there is none.

    HDF5 reports a failed write (a full disk, a quota) in its own words, with the system's errno
    inside, as an ``OSError`` without ``errno`` or, when it fails flushing on close, a
    ``RuntimeError``: both become the ``OSError`` they carry, so the message says the reason
    (``No space left on device``) and the code is 7. Any other exception is not the system's.
    """
    if not isinstance(exc, (OSError, RuntimeError)):
        return None
    found = _HDF5_ERRNO.search(str(exc))
    if found is None:
        return exc if isinstance(exc, OSError) else None
    code = int(found.group(1))
    return OSError(code, os.strerror(code))


def _writer_error(path: str | Path, exc: BaseException) -> OutputError | None:
    """The :class:`OutputError` of a writer's failure (:func:`_system_error`), naming ``path`` as the
    command was given it (not a temporary folder's path); None when the failure is not the system's."""
    system = _system_error(exc)
    return None if system is None else _output_error(Path(path), system)


def _output_error(target: Path, exc: OSError) -> OutputError:
    reason = exc.strerror or str(exc)
    if exc.errno in (errno.EPERM, errno.EACCES):
        reason += " (a read-only or immutable file or folder?)"
    return OutputError(f"cannot write {target}: {reason}")


# ----------------------------------------------------------------------------- locks


_HELD: dict[Path, list] = {}
_HELD_GUARD = threading.Lock()


def lock_path(path: str | Path) -> Path:
    """The sidecar lock file of ``path``: ``PATH.lock`` beside the real file (shortened for long names)."""
    target = real_target(path)
    name = target.name + ".lock"
    limit = name_max(target.parent if str(target.parent) else Path("."))
    if len(os.fsencode(name)) > limit:
        import hashlib

        digest = hashlib.sha256(os.fsencode(target.name)).hexdigest()[:16]
        name = os.fsencode(target.name)[: limit - 40].decode("utf-8", "ignore") + f".{digest}.lock"
    return target.with_name(name)


def _open_lock(key: Path) -> tuple[int, bool]:
    """Open (creating it if missing) the lock file ``key``; also whether this call created it."""
    while True:
        try:
            return os.open(key, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o666 & ~_umask() | 0o600), True
        except FileExistsError:
            pass
        try:
            return os.open(key, os.O_RDWR), False
        except FileNotFoundError:  # removed between the two opens by a writer that failed
            continue


def _is_current(fd: int, key: Path) -> bool:
    """Whether the open lock file ``fd`` is still the one named ``key`` (not removed or replaced)."""
    try:
        st = os.stat(key)
    except FileNotFoundError:
        return False
    fst = os.fstat(fd)
    return (st.st_dev, st.st_ino) == (fst.st_dev, fst.st_ino)


def _acquire(key: Path) -> tuple[int, bool]:
    """``flock`` the lock file ``key``: its descriptor, and whether this process created the file.

    A command that created the lock file and wrote nothing removes it (:func:`locked`); a process
    that waited on that file then takes the lock of the file now at ``key`` instead.
    """
    import fcntl

    while True:
        try:
            fd, created = _open_lock(key)
        except OSError as exc:
            raise OutputError(f"cannot create lock file {key}: {exc.strerror}") from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError as exc:  # a filesystem without flock (Lustre mounted without -o flock)
            os.close(fd)
            raise OutputError(f"cannot lock {key}: {exc.strerror} (its filesystem offers no flock; "
                              "see docs/scaling.md, model updates on a cluster)") from exc
        except BaseException:
            os.close(fd)
            raise
        if _is_current(fd, key):
            return fd, created
        os.close(fd)


def _lock_used(target: Path) -> None:
    """Record that ``target`` was replaced under its lock: the lock file then stays."""
    with _HELD_GUARD:
        entry = _HELD.get(lock_path(target))
        if entry is not None:
            entry[3] = True


@contextlib.contextmanager
def locked(path: str | Path) -> Iterator[None]:
    """Hold an exclusive advisory lock for a read-modify-write of ``path``.

    ``fcntl.flock`` on the sidecar ``PATH.lock`` (the file itself is replaced
    by rename, so it cannot carry the lock); released when the process ends,
    even by ``kill -9``. Re-entrant within one process. Taking the lock
    removes the stale temporaries of ``path`` (:func:`remove_stale_temporaries`).
    A lock file this call created is removed again, still locked, when
    ``path`` was not replaced under it (the command failed, was refused or
    interrupted), so a mistyped or unusable model leaves no ``.lock`` behind.

    Raises
    ------
    OutputError
        If the lock file cannot be created, or its filesystem offers no ``flock``.
    """
    import fcntl

    key = lock_path(path)
    with _HELD_GUARD:
        entry = _HELD.get(key)
        if entry is not None:
            entry[1] += 1
    if entry is None:
        fd, created = _acquire(key)
        entry = [fd, 1, created, False]  # descriptor, depth, created here, target replaced
        with _HELD_GUARD:
            _HELD[key] = entry
        remove_stale_temporaries(path)
    try:
        yield
    finally:
        with _HELD_GUARD:
            entry[1] -= 1
            last = entry[1] == 0
            if last:
                del _HELD[key]
        if last:
            if entry[2] and not entry[3]:
                with contextlib.suppress(OSError):
                    os.unlink(key)
            fcntl.flock(entry[0], fcntl.LOCK_UN)
            os.close(entry[0])


# ----------------------------------------------------------------------------- transactions


@dataclass
class _Staged:
    tmp: Path
    target: Path
    replace: Callable[[Path, Path], None]
    lock: contextlib.ExitStack | None = None


@dataclass
class Transaction:
    """The outputs of one command: staged as temporaries, renamed together by :meth:`commit`.

    Files are renamed first, then the new output folders: a folder the command creates is
    written as a hidden temporary folder (``pending``) and renamed into place last, so that
    even ``kill -9`` leaves no partial folder of outputs.
    """

    staged: list[_Staged] = field(default_factory=list)
    pending: dict[Path, Path] = field(default_factory=dict)
    notes: list[Callable[[], None]] = field(default_factory=list)

    def temporaries(self) -> set[Path]:
        return {s.tmp for s in self.staged} | set(self.pending.values())

    def add(self, item: _Staged) -> None:
        for s in self.staged:
            if s.target == item.target:
                raise OutputError(f"two outputs of this command would both be written to {item.target}")
        self.staged.append(item)

    def _inside(self, path: str | Path) -> Path | None:
        p = Path(os.path.abspath(path))
        for anc in (p, *p.parents):
            tmp = self.pending.get(anc)
            if tmp is not None:
                return tmp / p.relative_to(anc)
        return None

    def translate(self, path: str | Path) -> Path:
        """Where ``path`` is written now: inside the temporary of a new output folder, or itself."""
        inside = self._inside(path)
        return Path(path) if inside is None else inside

    def make_folder(self, folder: Path) -> None:
        """Prepare a new output folder: a hidden temporary folder renamed into place at the commit."""
        final = Path(os.path.abspath(folder))
        inside = self._inside(final)
        try:
            if inside is not None:  # within a new output folder: a plain folder in its temporary
                inside.mkdir(exist_ok=True)
                return
            if final.is_dir():
                return
            if final.exists() or final.is_symlink():
                raise OutputError(f"cannot create folder {folder}: something else is there")
            remove_dead_temporaries(final)
            tmp = final.parent / temp_name(final, ".d")
            tmp.mkdir()
        except OSError as exc:
            raise _output_error(Path(folder), exc) from exc
        self.pending[final] = tmp

    def commit(self) -> None:
        """Rename every staged temporary over its target, then the new folders (signals held off)."""
        folders = set()
        with _signals_held():
            while self.staged:
                s = self.staged[0]
                try:
                    s.replace(s.tmp, s.target)
                except OSError as exc:
                    raise _output_error(s.target, exc) from exc
                self.staged.pop(0)
                folders.add(s.target.parent)
                if s.lock is not None:
                    _lock_used(s.target)
                    s.lock.close()
            while self.pending:
                final, tmp = next(iter(self.pending.items()))
                try:
                    if final.exists() or final.is_symlink():
                        raise OSError(errno.EEXIST, "it appeared while the command ran")
                    os.rename(tmp, final)
                except OSError as exc:
                    raise _output_error(final, exc) from exc
                del self.pending[final]
                folders.add(final.parent)
        for f in folders:
            _fsync_folder(f)
        notes, self.notes = self.notes, []
        for note in notes:
            note()

    def discard(self) -> None:
        """Remove every temporary, and the temporary folders of new output folders."""
        for s in self.staged:
            _remove(s.tmp)
            if s.lock is not None:
                s.lock.close()
        self.staged.clear()
        self.notes.clear()
        for tmp in self.pending.values():
            _remove(tmp)
        self.pending.clear()


_TRANSACTION: Transaction | None = None


@contextlib.contextmanager
def transaction() -> Iterator[Transaction]:
    """Run a command's work; its outputs appear all together at the end, or none on failure."""
    global _TRANSACTION
    if _TRANSACTION is not None:
        yield _TRANSACTION
        return
    tr = Transaction()
    _TRANSACTION = tr
    try:
        yield tr
        tr.commit()
    except BaseException:
        tr.discard()
        raise
    finally:
        _TRANSACTION = None


def after_commit(note: Callable[[], None]) -> bool:
    """Run ``note`` once the current transaction's outputs are in place; False when there is none."""
    if _TRANSACTION is None:
        return False
    _TRANSACTION.notes.append(note)
    return True


def make_output_folder(folder: str | Path) -> Path:
    """Create an output folder; in a :func:`transaction`, it appears only when the command succeeds.

    Returns the folder's path as given: writers inside it are redirected (:func:`atomic_path`).
    """
    p = Path(folder)
    if _TRANSACTION is not None:
        _TRANSACTION.make_folder(p)
    elif not p.is_dir():
        try:
            p.mkdir()
        except OSError as exc:
            raise _output_error(p, exc) from exc
    return p


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Hold off SIGINT/SIGTERM while outputs are renamed, so they appear all or none."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    sigs = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _remove(p: Path) -> None:
    with contextlib.suppress(OSError):
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink()


def _where(path: str | Path) -> Path:
    """Where ``path`` is written now (inside the temporary of a new output folder, or itself)."""
    return _TRANSACTION.translate(path) if _TRANSACTION is not None else Path(path)


def _fsync_file(p: Path) -> None:
    with open(p, "rb") as fh:
        os.fsync(fh.fileno())


def _stage(target: Path, tmp: Path, replace: Callable[[Path, Path], None],
           lock: contextlib.ExitStack | None) -> None:
    item = _Staged(tmp, target, replace, lock)
    if _TRANSACTION is not None:
        _TRANSACTION.add(item)
        return
    try:
        replace(tmp, target)
        if lock is not None:
            _lock_used(target)
    except OSError as exc:
        raise _output_error(target, exc) from exc
    finally:
        if lock is not None:
            lock.close()
    _fsync_folder(target.parent if str(target.parent) else Path("."))


@contextlib.contextmanager
def atomic_path(path: str | Path, lock: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; when the block succeeds, it replaces ``path``.

    The temporary is fsynced, then renamed over the target (over the file a
    symbolic link points to, keeping the link): at once, or at the end of the
    current :func:`transaction`. The target is always either the old file or
    the new one, whole, even after a crash, ``kill -9`` or Ctrl-C. On any
    exception the temporary is removed and the target left untouched.

    Parameters
    ----------
    path : str or Path
    lock : bool
        Hold :func:`locked` on the target from now until the rename, if the
        target has a lock file (a model that ``update`` locked before); a
        file never locked gets no lock file from a plain write.

    Raises
    ------
    OutputError
        Missing or read-only folder, a folder or non-regular file as target,
        a full disk, a rename refused (immutable file).
    """
    target = check_output(_where(path), option="output")
    assert target is not None
    remove_dead_temporaries(target)
    stack = contextlib.ExitStack()
    if lock and (lock_path(target).exists() or lock_path(target) in _HELD):
        stack.enter_context(locked(target))
    folder = target.parent if str(target.parent) else Path(".")
    try:
        tmp = folder / temp_name(target)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666 & ~_umask())
        os.close(fd)
    except OSError as exc:
        stack.close()
        raise _output_error(target, exc) from exc
    try:
        yield tmp
        _fsync_file(tmp)
    except (OSError, RuntimeError) as exc:
        _remove(tmp)
        stack.close()
        error = _writer_error(path, exc)
        if error is None:
            raise
        raise error from exc
    except BaseException:
        _remove(tmp)
        stack.close()
        raise
    try:
        _stage(target, tmp, os.replace, stack)
    except BaseException:
        _remove(tmp)
        raise


def folder_is_ours(folder: Path, owned: Callable[[os.DirEntry], bool]) -> str | None:
    """The first entry of ``folder`` that ``owned`` does not accept, or None."""
    with os.scandir(folder) as it:
        for entry in it:
            if not owned(entry):
                return entry.name
    return None


def _replace_folder(src: Path, dst: Path, owned: Callable[[os.DirEntry], bool]) -> None:
    """Rename folder ``src`` over ``dst``; an existing ``dst`` must hold only entries ``owned`` accepts."""
    if not (dst.is_dir() and not dst.is_symlink()):
        os.replace(src, dst)
        return
    stranger = folder_is_ours(dst, owned)
    if stranger is not None:
        raise OSError(errno.ENOTEMPTY, f"it holds {stranger}, which gesturecli did not write; "
                                       "give a new or empty folder")
    aside = dst.parent / temp_name(dst, ".old")
    os.replace(dst, aside)
    try:
        os.replace(src, dst)
    except OSError:
        os.replace(aside, dst)
        raise
    with os.scandir(aside) as it:
        for entry in list(it):
            with contextlib.suppress(OSError):
                os.unlink(entry.path)
    with contextlib.suppress(OSError):
        os.rmdir(aside)


@contextlib.contextmanager
def atomic_folder(path: str | Path, owned: Callable[[os.DirEntry], bool] | None = None) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; when the block succeeds, it replaces ``path``.

    An existing folder at ``path`` is replaced only if every entry in it is
    one gesturecli writes there (``owned``; default: a regular file whose
    name the new folder also holds): this never deletes what gesturecli did
    not write. Renamed at once or at the end of the current :func:`transaction`.

    Raises
    ------
    OutputError
        The folder holds other files, or cannot be written.
    """
    target = check_output(_where(path), folder=True, option="output")
    with atomic_entry(target, owned) as inner:
        inner.mkdir()
        yield inner


@contextlib.contextmanager
def atomic_entry(path: str | Path, owned: Callable[[os.DirEntry], bool] | None = None) -> Iterator[Path]:
    """Yield a path that does not exist yet, to be created as a file or a folder by the block.

    For writers that insist on creating their output themselves (bag writers).
    On success it replaces ``path`` like :func:`atomic_path` (a file) or
    :func:`atomic_folder` (a folder, under the same ownership rule).
    """
    target = check_output(_where(path), folder=None, option="output")
    assert target is not None
    remove_dead_temporaries(target)
    folder = target.parent if str(target.parent) else Path(".")
    try:
        holder = folder / temp_name(target, ".d")
        holder.mkdir()
    except OSError as exc:
        raise _output_error(target, exc) from exc
    inner = holder / target.name
    try:
        yield inner
        if not inner.exists():
            raise OutputError(f"cannot write {target}: nothing was written")
    except (OSError, RuntimeError) as exc:
        _remove(holder)
        error = _writer_error(path, exc)
        if error is None:
            raise
        raise error from exc
    except BaseException:
        _remove(holder)
        raise

    def ours(entry: os.DirEntry) -> bool:
        if owned is not None:
            return owned(entry)
        return entry.is_file(follow_symlinks=False) and (inner / entry.name).exists()

    def replace(src: Path, dst: Path) -> None:
        if inner.is_dir():
            _replace_folder(inner, dst, ours)
        elif dst.is_dir() and not dst.is_symlink():
            raise OSError(errno.EISDIR, "it is a folder")
        else:
            os.replace(inner, dst)
        with contextlib.suppress(OSError):
            os.rmdir(src)

    try:
        _stage(target, holder, replace, None)
    except BaseException:
        _remove(holder)
        raise


# ----------------------------------------------------------------------------- text outputs


def write_text(path: str | Path, text: str) -> None:
    """Write a UTF-8 text file atomically; ``-`` writes to standard output."""
    if is_stdout(path):
        write_stdout(text)
        return
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)


def write_stdout(text: str) -> None:
    """Write text to standard output and flush it (errors handled by the CLI's ``main``)."""
    if sys.stdout is None:
        raise OutputError("cannot write to standard output: it is closed")
    sys.stdout.write(text)
    sys.stdout.flush()


