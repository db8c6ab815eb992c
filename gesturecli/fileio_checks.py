"""Checks before any work: inputs that can be read, outputs that can and may be written, memory.

The rules are those of :mod:`gesturecli.fileio` (``docs/cli.md#files``): an input
is a regular file (or a folder where a command reads folders), an output never
replaces an input, a folder or a file that is not regular; ``-`` is standard
output for text outputs only; an array over the memory budget is refused
before it is allocated. Re-exported by :mod:`gesturecli.fileio`.
"""

from __future__ import annotations

import errno
import os
import stat
from collections.abc import Sequence
from pathlib import Path

from gesturecli.errors import InputError, OutputError, UsageError

#: The output name meaning standard output (text outputs only).
STDOUT = "-"


def is_stdout(path: str | Path | None) -> bool:
    """Whether an output option names standard output (``-o -``)."""
    return path is not None and str(path) == STDOUT


def name_max(folder: Path) -> int:
    """The longest file name ``folder``'s file system allows, in bytes (255 when it does not say)."""
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError):
        return 255


# ----------------------------------------------------------------------------- inputs


def check_input(path: str | Path, what: str = "input", folder_ok: bool = False) -> Path:
    """Refuse an input that is missing, unreadable, or not a regular file.

    Parameters
    ----------
    path : str or Path
    what : str
        The kind of file, for the message (``"model"``, ``"demonstration"``).
    folder_ok : bool
        Accept a folder (ROS 2 bags, folders of recordings or models).

    Returns
    -------
    Path

    Raises
    ------
    InputError
        Missing, not readable, a folder (unless ``folder_ok``), or a FIFO,
        socket or device, which could block forever or never end.
    """
    p = Path(path)
    label = f"{what} {p}" if what else str(p)
    if not str(path):
        raise InputError(f"{what or 'input'}: empty file name")
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise InputError(f"{label} does not exist") from None
    except OSError as exc:
        raise InputError(f"cannot read {label}: {exc.strerror or exc}") from exc
    if stat.S_ISDIR(st.st_mode):
        if not folder_ok:
            raise InputError(f"{label} is a folder, not a file")
    elif not stat.S_ISREG(st.st_mode):
        raise InputError(f"{label} is not a regular file ({_kind(st.st_mode)}); give a file")
    if not os.access(p, os.R_OK | (os.X_OK if stat.S_ISDIR(st.st_mode) else 0)):
        raise InputError(f"{label} is not readable (permission denied)")
    return p


def _kind(mode: int) -> str:
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    return "not a regular file"


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether two paths name the same file (device and inode, through links)."""
    try:
        sa, sb = os.stat(a), os.stat(b)
    except (OSError, ValueError):
        return False
    return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)


# ----------------------------------------------------------------------------- outputs


def real_target(path: str | Path) -> Path:
    """Where writing ``path`` lands: the file a symbolic link points to, else ``path``."""
    p = Path(path)
    try:
        link = stat.S_ISLNK(os.lstat(p).st_mode)
    except (OSError, ValueError):
        link = False
    return Path(os.path.realpath(p)) if link else p


def check_output(path: str | Path, inputs: Sequence[str | Path] = (), *, text: bool = False,
                 folder: bool | None = False, option: str = "-o") -> Path | None:
    """Refuse, before any work, an output the command could not or must not write.

    Parameters
    ----------
    path : str or Path
        The output as given; ``-`` is standard output.
    inputs : sequence of path
        The command's inputs (files or folders): the output must not be one
        of them, nor, for a folder input, inside it as one of its files.
    text : bool
        A text output (table, CSV, JSON): ``-`` is accepted.
    folder : bool or None
        True: the output is a folder (PNG frames, figures, saved models),
        which may exist as a folder; False: a file; None: either (bags).
    option : str
        The option's name, for the messages.

    Returns
    -------
    Path or None
        The path to write (a symbolic link resolved), or None for standard output.

    Raises
    ------
    UsageError
        Empty name, ``-`` for a binary output, an output that is an input.
    OutputError
        A folder where a file is wanted, a file that is not regular (device,
        FIFO, socket), a missing or read-only folder, a name too long.
    """
    text_path = str(path)
    if text_path == "":
        raise UsageError(f"{option} needs a file name, got ''")
    if text_path == STDOUT:
        if text:
            return None
        raise UsageError(f"{option} -: standard output is only for text outputs (tables, CSV, JSON); "
                         "give a file name")
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if len(os.fsencode(p.name)) > name_max(parent):
        raise OutputError(f"cannot write {p}: file name longer than {name_max(parent)} bytes")
    for inp in inputs:
        if same_file(p, inp):
            raise UsageError(f"{option} {p} is the input {inp}: refusing to replace an input; "
                             "give another output name")
    target = real_target(p)
    try:
        st = os.stat(target)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        if exc.errno == errno.ENAMETOOLONG:
            raise OutputError(f"cannot write {p}: file name too long") from exc
        raise OutputError(f"cannot write {p}: {exc.strerror or exc}") from exc
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            if folder is False:
                raise OutputError(f"cannot write {p}: it is a folder; give a file name")
            if not os.access(target, os.W_OK | os.X_OK):
                raise OutputError(f"cannot write into {p}: the folder is not writable")
        elif not stat.S_ISREG(st.st_mode):
            raise OutputError(f"cannot write {p}: it is {_kind(st.st_mode)}, not a regular file; "
                              "refusing to replace it")
        elif folder is True:
            raise OutputError(f"cannot write into {p}: it is a file, not a folder")
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(f"cannot write {p}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write {p}: folder {parent} is not writable")
    if len(os.fsencode(target.name)) > name_max(parent):
        raise OutputError(f"cannot write {p}: file name longer than {name_max(parent)} bytes")
    return target


# ----------------------------------------------------------------------------- memory


def memory_budget() -> int:
    """Bytes a command may allocate for one array: ``GESTURECLI_MAX_MEMORY`` or half the RAM."""
    env = os.environ.get("GESTURECLI_MAX_MEMORY")
    if env:
        try:
            return int(float(env))
        except ValueError:
            pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2)
    except (OSError, ValueError):
        return 4 << 30


def check_memory(n_bytes: float, what: str, hint: str = "") -> None:
    """Refuse, before allocating, an estimated ``n_bytes`` over :func:`memory_budget`.

    Raises
    ------
    UsageError
        ``what needs about X GiB, more than the Y GiB budget``.
    """
    budget = memory_budget()
    if n_bytes > budget:
        raise UsageError(f"{what} needs about {n_bytes / 2**30:.1f} GiB of memory, more than the "
                         f"{budget / 2**30:.1f} GiB allowed (half the RAM, or GESTURECLI_MAX_MEMORY)"
                         + (f"; {hint}" if hint else ""))


def check_room(path: str | Path, n_bytes: int) -> None:
    """Refuse, before writing, a file of about ``n_bytes`` the system would not take whole.

    For a writer whose own failure midway cannot be handled cleanly (HDF5 crashes in
    ``H5Fclose`` after one of its writes failed): the error that write would have met, raised
    before the first byte. The file system's free space is what this user may fill (root: the
    reserved blocks too); the space can still run out while the file is written, by another
    program's writes.

    Raises
    ------
    OSError
        ``EFBIG`` when ``ulimit -f`` (``RLIMIT_FSIZE``) is below ``n_bytes``, ``ENOSPC`` when the
        file system of ``path``'s folder has less than ``n_bytes`` free; :func:`gesturecli.fileio.atomic_path`
        makes either exit 7, ``cannot write OUT: <reason>``.
    """
    import resource

    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    if soft != resource.RLIM_INFINITY and n_bytes > soft:
        raise OSError(errno.EFBIG, os.strerror(errno.EFBIG), str(path))
    fs = os.statvfs(Path(path).parent)
    free = (fs.f_bfree if os.geteuid() == 0 else fs.f_bavail) * fs.f_frsize
    if n_bytes > free:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
