"""Reading inputs safely, the path policy for what a scene may name, and writing outputs
atomically. The base layer: it imports nothing else of wgshlb.

Inputs: only regular files are read (a FIFO, a device or a folder is refused without
reading it, and a FIFO never blocks the open), each kind with a size limit.
Paths: shader entries are `.shlb` files or folders of them, meshes `.obj` files; folders
are scanned with a bounded walk; with a root every path must resolve inside it.
Outputs: the exact path given, written through a temporary file in the same folder and
renamed over the target, so a failed write leaves the previous file untouched. The data
is encoded in memory first, so an encoder's bug leaves no file and the OS's reason for a
failed write (disk full) reaches the message; writers such as ndarray.tofile hide it.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
import tempfile
from pathlib import Path

MIB = 1024 * 1024
# Far above any real input, low enough that a runaway file cannot exhaust memory.
SHLB_LIMIT = 64 * MIB  # one .shlb source file
SCENE_LIMIT = 64 * MIB  # one scene TOML file
OBJ_LIMIT = 512 * MIB  # one Wavefront OBJ mesh
IMAGE_LIMIT = 256 * MIB  # one texture image file (PNG, JPEG, ...)
SCAN_LIMIT = 10_000  # folder entries visited when scanning a folder for .shlb files

# What the package installs beside its code: the shipped shaders and their images.
PACKAGE_DATA = Path(__file__).resolve().parent / "assets"
SHIPPED_SHADERS = PACKAGE_DATA / "shaders"

SHLB_SUFFIX = ".shlb"
OBJ_SUFFIX = ".obj"

_READ_CHUNK = 1 * MIB


class FileError(Exception):
    """A file that cannot be read or written: its path and the reason (never None)."""

    verb = "use"

    def __init__(self, path: str | os.PathLike[str], reason: str) -> None:
        self.path = shown_path(path)
        self.reason = reason
        super().__init__(f"cannot {self.verb} {self.path}: {reason}")


class ReadError(FileError):
    verb = "read"


class WriteError(FileError):
    verb = "write"


class PathRefused(Exception):
    """A path the policy does not allow (wrong kind, outside the root, too large a folder);
    nothing was read from it. The message names the path as the user wrote it."""


def os_reason(error: OSError) -> str:
    """The reason an OS call failed, for a message: never None or empty."""
    return error.strerror or str(error) or type(error).__name__


def shown_path(path: str | os.PathLike[str]) -> str:
    """A path as a message shows it: a NUL byte written as TOML and JSON write it."""
    return os.fspath(path).replace("\0", "\\u0000")


def path_fault(path: str | os.PathLike[str]) -> str | None:
    """Why no OS call can take `path`, or None: a TOML or Python string may hold a NUL
    byte, a path cannot (the OS reads it as the end of the name)."""
    return "a path cannot contain a NUL byte" if "\0" in os.fspath(path) else None


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    return "not a regular file"


def _not_regular(mode: int) -> str:
    return f"not a regular file (it is {_kind(mode)})"


def _size_text(size: int) -> str:
    return f"{size // MIB} MiB" if size >= MIB and size % MIB == 0 else f"{size} bytes"


def _too_large(limit: int) -> str:
    return f"larger than the {_size_text(limit)} limit for this kind of file"


# --------------------------------------------------------------------------- inputs


def read_input(path: str | os.PathLike[str], limit: int, follow_links: bool = True) -> bytes:
    """The bytes of a regular file of at most `limit` bytes; raises ReadError otherwise.
    With `follow_links` false, a symbolic link is refused too (what a shared cache
    folder may hold is not followed anywhere)."""
    fault = path_fault(path)
    if fault is not None:
        raise ReadError(path, fault)
    try:
        # stat first, so a device is never even opened (opening one can have effects).
        mode = (os.stat(path) if follow_links else os.lstat(path)).st_mode
        if not stat.S_ISREG(mode):
            raise ReadError(path, _not_regular(mode))
        # O_NONBLOCK: should the path have become a FIFO since, the open does not wait
        # for a writer; fstat below then refuses it.
        flags = os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC
        fd = os.open(path, flags if follow_links else flags | os.O_NOFOLLOW)
    except OSError as error:
        raise ReadError(path, os_reason(error)) from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise ReadError(path, _not_regular(info.st_mode))
        if info.st_size > limit:
            raise ReadError(path, _too_large(limit))
        chunks: list[bytes] = []
        total = 0
        # At most limit + 1 bytes: a file that grows while it is read is still refused.
        while total <= limit:
            chunk = os.read(fd, min(_READ_CHUNK, limit + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
        if total > limit:
            raise ReadError(path, _too_large(limit))
        return b"".join(chunks)
    except OSError as error:
        raise ReadError(path, os_reason(error)) from None
    finally:
        os.close(fd)


# --------------------------------------------------------------------------- path policy


def has_suffix(path: str | os.PathLike[str], suffix: str) -> bool:
    """Whether the file name ends in `suffix` (.obj in any case; .shlb as written, the
    same rule the folder scan uses)."""
    name = os.fspath(path)
    return name.lower().endswith(suffix) if suffix == OBJ_SUFFIX else name.endswith(suffix)


def confine(path: Path, root: Path | None, shown: str | None = None) -> Path:
    """`path` resolved (symlinks followed, `..` removed); with a root, it must lie inside
    the resolved root. PathRefused when it is outside, or cannot be resolved at all (a
    NUL byte, a symlink loop). Nothing is opened: every path a scene names passes here
    before it is read."""
    name = shown_path(shown if shown is not None else path)
    fault = path_fault(path)
    if fault is not None:
        raise PathRefused(f"cannot read {name}: {fault}")
    try:
        resolved = path.resolve()
    except RuntimeError:  # how Python before 3.13 reports a symlink loop
        raise PathRefused(f"cannot read {name}: {os.strerror(errno.ELOOP)}") from None
    except OSError as error:
        raise PathRefused(f"cannot read {name}: {os_reason(error)}") from None
    if root is not None and not resolved.is_relative_to(root.resolve()):
        through = "" if resolved == Path(os.path.abspath(path)) else f" (it resolves to {resolved})"
        raise PathRefused(f"{name} is outside the --root folder {root.resolve()}{through}")
    return resolved


def scan_shlb(folder: Path) -> list[Path]:
    """The .shlb files under `folder`, sorted. The walk does not follow symlinked folders,
    skips hidden folders (.git, .venv) and visits at most SCAN_LIMIT entries, so a folder
    such as / is refused quickly rather than scanned."""
    found: list[Path] = []
    visited = 0
    pending = [folder]
    while pending:
        current = pending.pop()
        try:
            with os.scandir(current) as entries:
                for entry in entries:
                    visited += 1
                    if visited > SCAN_LIMIT:
                        raise PathRefused(f"{folder} is too large to scan (more than "
                                          f"{SCAN_LIMIT} entries); name its .shlb files or "
                                          f"a smaller folder")
                    if entry.is_dir(follow_symlinks=False):
                        if not entry.name.startswith("."):
                            pending.append(Path(entry.path))
                    elif has_suffix(entry.name, SHLB_SUFFIX):
                        found.append(Path(entry.path))
        except OSError as error:
            raise PathRefused(f"cannot scan {current}: {os_reason(error)}") from None
    return sorted(found)


def shader_files(path: Path, root: Path | None = None, shown: str | None = None) -> list[Path]:
    """The .shlb files one scene `shaders` entry names: the file itself, or those found in
    the folder; with a root, each must resolve inside it. Raises PathRefused."""
    name = shown_path(shown if shown is not None else path)
    confine(path, root, name)
    try:
        is_dir, exists = path.is_dir(), os.path.lexists(path)
    except OSError as error:  # a name too long for the file system, say
        raise PathRefused(f"cannot read {name}: {os_reason(error)}") from None
    if is_dir:
        files = scan_shlb(path)
        if root is not None:  # without one, read_source says why a file cannot be read
            for file in files:
                confine(file, root)
        return files
    if not has_suffix(path, SHLB_SUFFIX):
        raise PathRefused(f"{name} is not a {SHLB_SUFFIX} file or a folder of them")
    if not exists:
        raise PathRefused(f"{name}: no such file or folder")
    return [path]


def mesh_file(path: Path, root: Path | None = None, shown: str | None = None) -> Path:
    """The resolved path of a mesh file: an .obj, inside the root when there is one."""
    name = shown_path(shown if shown is not None else path)
    if not has_suffix(path, OBJ_SUFFIX):
        raise PathRefused(f"{name} is not an {OBJ_SUFFIX} file")
    return confine(path, root, name)


# --------------------------------------------------------------------------- outputs


def check_output(path: Path) -> None:
    """Refuse, before any work, an output that cannot be written: its folder must exist,
    and the path must be a regular file or nothing (a device, FIFO or folder is never
    replaced by a file). Raises WriteError."""
    folder = path.parent
    try:
        folder_mode = os.stat(folder).st_mode
    except FileNotFoundError:
        raise WriteError(path, f"no such folder {folder}") from None
    except OSError as error:
        raise WriteError(path, f"folder {folder}: {os_reason(error)}") from None
    if not stat.S_ISDIR(folder_mode):
        raise WriteError(path, f"{folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise WriteError(path, f"folder {folder} is not writable")
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return
    except OSError as error:
        raise WriteError(path, os_reason(error)) from None
    if not stat.S_ISREG(mode):
        raise WriteError(path, _not_regular(mode))


def _new_mode(path: Path) -> int:
    """The permission bits the written file gets: those of the file it replaces, else
    what a plain open() would give (mkstemp's files are 0600)."""
    try:
        return os.stat(path).st_mode & 0o7777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def write_atomic(path: Path, data: bytes | memoryview) -> None:
    """Write exactly `path` with `data`: into a temporary file in the same folder, flushed
    to disk, then renamed over `path`. On any error the temporary file is removed and a
    previous file at `path` is untouched; an OSError becomes WriteError."""
    check_output(path)  # again: the folder may have changed since the check before work
    try:
        fd, temp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as error:
        raise WriteError(path, os_reason(error)) from None
    try:
        with os.fdopen(fd, "wb") as out:
            out.write(data)
            out.flush()
            os.fchmod(out.fileno(), _new_mode(path))
            os.fsync(out.fileno())
        os.replace(temp, path)
    except BaseException as error:
        with contextlib.suppress(OSError):
            os.unlink(temp)
        if isinstance(error, OSError):
            raise WriteError(path, os_reason(error)) from None
        raise
