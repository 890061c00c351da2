"""File input and output that never trusts the file system.

- Atomic output: nothing half-written is ever left under the final name; a full disk, a
  read-only folder or a file standing where a folder is needed is an
  :class:`~depthbench.core.errors.OutputError` naming the output, not a traceback.
- :func:`read_text_file`: a text input, with one-line errors for a missing file, a folder, or
  bytes that are not UTF-8 (naming the line of the first bad byte).
- :func:`capture_native_stderr`: what native libraries (libpng, OpenCV, ffmpeg, HDF5) print on
  file descriptor 2 is captured, so that an error stays one line.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import sys
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path

from depthbench.core.errors import InputError, OutputError

__all__ = ["atomic_path", "atomic_dir", "replace_dir", "write_text_atomic", "partial_name", "make_dirs",
           "check_output_folder", "output_error", "OUTPUT_ERRNOS", "read_file_bytes", "read_text_file",
           "capture_native_stderr", "NativeOutput"]

#: errno values that mean "this output cannot be written here" (not a bug): the command line
#: reports them in one line naming the output.
OUTPUT_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.ENOTDIR,
                           errno.EISDIR, errno.EEXIST, errno.EFBIG, errno.EIO})


def output_error(path: str | os.PathLike, exc: OSError) -> OutputError:
    """An :class:`OutputError` naming ``path`` for an OS-level write failure ``exc`` (one line)."""
    code = exc.errno
    if code == errno.ENOSPC or code == errno.EDQUOT:
        what = f"cannot write: the disk is full ({errno.errorcode.get(code, code)})"
    elif code == errno.ENOTDIR or code == errno.EEXIST:
        where = getattr(exc, "filename", None)
        what = f"cannot write: {where or 'a parent'} is a file, not a folder"
    elif code is not None and code in errno.errorcode:
        what = f"cannot write: {os.strerror(code)} ({errno.errorcode[code]})"
    else:
        what = "cannot write: " + " ".join(str(exc).split())[:160]
    return OutputError(path, what)


def check_output_folder(path: str | os.PathLike) -> Path:
    """Check that the folder ``path`` exists or can be made: no file stands at it or above it.

    Raises :class:`OutputError` naming the file in the way; creates nothing.
    """
    path = Path(path)
    for p in (path, *path.parents):
        if p.exists():
            if not p.is_dir():
                raise OutputError(p, "is a file, expected a folder" + ("" if p == path else f" (to hold {path})"))
            break
    return path


def make_dirs(path: str | os.PathLike) -> Path:
    """Create the folder ``path`` (and its parents); a file in the way is an :class:`OutputError`."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        if exc.errno in (errno.EEXIST, errno.ENOTDIR):
            check_output_folder(path)
        if exc.errno in OUTPUT_ERRNOS:
            raise output_error(path, exc) from None
        raise
    return path


def partial_name(path: str | os.PathLike) -> Path:
    """The temporary name used while ``path`` is being written: ``<path>.partial``."""
    path = Path(path)
    return path.with_name(path.name + ".partial")


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it to ``path`` only if the block succeeds.

    On an exception the temporary file is removed and the exception propagates, so a crash never
    leaves a file that looks complete.
    """
    path = Path(path)
    tmp = partial_name(path)
    make_dirs(path.parent)
    if tmp.exists():
        tmp.unlink()
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(exc, OSError) and exc.errno in OUTPUT_ERRNOS:
            raise output_error(path, exc) from None
        raise


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike) -> Iterator[Path]:
    """Like :func:`atomic_path` for a directory: build ``<path>.partial/``, then rename it.

    An existing directory at ``path`` is replaced only once the new one is complete.
    """
    path = Path(path)
    tmp = partial_name(path)
    make_dirs(path.parent)
    if tmp.exists():
        shutil.rmtree(tmp)
    try:
        tmp.mkdir()
        yield tmp
    except BaseException as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        if isinstance(exc, OSError) and exc.errno in OUTPUT_ERRNOS:
            raise output_error(path, exc) from None
        raise
    replace_dir(tmp, path)


def replace_dir(src: str | os.PathLike, dst: str | os.PathLike) -> Path:
    """Move the finished folder ``src`` to ``dst``; an existing ``dst`` is first renamed to
    ``<dst>.old`` and removed only once ``src`` is in place."""
    src, dst = Path(src), Path(dst)
    if dst.exists():
        old = dst.with_name(dst.name + ".old")
        shutil.rmtree(old, ignore_errors=True)
        os.replace(dst, old)
        os.replace(src, dst)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(src, dst)
    return dst


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def read_file_bytes(path: str | os.PathLike, *, what: str = "file") -> bytes:
    """The bytes of an input file; a missing, folder or unreadable one is an InputError naming it."""
    try:
        return Path(path).read_bytes()
    except FileNotFoundError:
        raise InputError(path, f"no such {what}") from None
    except IsADirectoryError:
        raise InputError(path, f"is a folder, expected a {what}") from None
    except OSError as exc:
        raise InputError(path, f"cannot read the {what} ({os.strerror(exc.errno) if exc.errno else exc})") from None


def read_text_file(path: str | os.PathLike, *, what: str = "file") -> str:
    """The UTF-8 text of an input file (a leading byte-order mark is dropped).

    Raises :class:`~depthbench.core.errors.InputError` naming the file for a missing file, a
    folder, an unreadable file, or bytes that are not UTF-8 (with the line of the first one).
    """
    path = Path(path)
    data = read_file_bytes(path, what=what)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise InputError(path, f"not a text {what} (byte 0x{data[exc.start]:02x} is not UTF-8)", line=line) from None
    if "\x00" in text:
        line = text[: text.index("\x00")].count("\n") + 1
        raise InputError(path, f"not a text {what} (it contains NUL bytes)", line=line)
    return text[1:] if text.startswith("\ufeff") else text


class NativeOutput:
    """What a block run under :func:`capture_native_stderr` printed (filled in when it ends).

    Attributes:
        text: what descriptor 2 received while the block ran (at most 8 KiB).
        shared: another thread's capture ran at the same time, so ``text`` may hold what that
            thread's native code printed too (see :func:`capture_native_stderr`).
    """

    def __init__(self):
        self.text = ""
        self.shared = False

    @property
    def first_line(self) -> str:
        """The first non-empty line, without OpenCV's ``[ WARN:0@0.1] global file.cpp:12 func`` prefix."""
        for line in self.text.splitlines():
            line = line.strip()
            if line.startswith("[") and "]" in line:
                line = line.split("]", 1)[1].strip()
                parts = line.split(" ", 3)
                if len(parts) == 4 and parts[0] == "global":
                    line = parts[3]
            if line:
                return line[:200]
        return ""


#: Bytes of a capture's output kept in :attr:`NativeOutput.text`.
_CAPTURE_BYTES = 8192


class _SharedRedirect:
    """Descriptor 2 of this process, redirected into one capture file while any capture runs.

    Threads share the process's descriptors, so the captures running at one time share one
    redirection: the first to start redirects descriptor 2, the last to end restores it, and each
    reads what the file received while it ran. A capture started with ``alone`` waits until no
    other capture runs and keeps new ones waiting until it ends (a nested capture, inside one
    the same thread already runs, never waits).
    """

    def __init__(self):
        self.pid = os.getpid()
        self.cond = threading.Condition()
        self.local = threading.local()  # .depth: captures this thread runs
        self.active = 0  # captures running
        self.started = 0  # captures started so far (to tell whether another one overlapped)
        self.alone = False  # a capture that runs alone is running
        self.waiting_alone = 0
        self.saved: int | None = None  # the descriptor 2 to restore while redirected
        self.file = None

    def _capture_file(self):
        if self.file is None:
            self.file = tempfile.TemporaryFile()
        self.file.seek(0)
        self.file.truncate()
        return self.file

    def enter(self, alone: bool) -> tuple:
        depth = getattr(self.local, "depth", 0)
        alone = alone and depth == 0
        with self.cond:
            if alone:
                self.waiting_alone += 1
                while self.active or self.alone:
                    self.cond.wait()
                self.waiting_alone -= 1
                self.alone = True
            elif depth == 0:
                while self.alone or self.waiting_alone:
                    self.cond.wait()
            if self.active == 0:
                try:
                    sys.stderr.flush()
                except (AttributeError, ValueError):
                    pass
                try:
                    self.saved = os.dup(2)
                except OSError:  # no descriptor 2 at all: nothing to capture
                    self.saved = None
                if self.saved is not None:
                    os.dup2(self._capture_file().fileno(), 2)
            self.active += 1
            self.started += 1
            self.local.depth = depth + 1
            offset = os.lseek(self.file.fileno(), 0, os.SEEK_CUR) if self.saved is not None else 0
            return alone, self.started, self.active > 1, offset

    def leave(self, token: tuple, out: NativeOutput) -> None:
        alone, mine, overlapped, offset = token
        with self.cond:
            if self.saved is not None:
                out.text = self._read(offset).decode("utf-8", errors="replace")
            out.shared = overlapped or self.started != mine
            self.active -= 1
            self.local.depth -= 1
            if alone:
                self.alone = False
            if self.active == 0 and self.saved is not None:
                os.dup2(self.saved, 2)
                os.close(self.saved)
                self.saved = None
            self.cond.notify_all()

    def _read(self, offset: int) -> bytes:
        fd = self.file.fileno()
        end = os.lseek(fd, 0, os.SEEK_CUR)
        size = min(_CAPTURE_BYTES, end - offset)
        if hasattr(os, "pread"):  # leaves the offset where the other captures' output goes
            return os.pread(fd, size, offset)
        os.lseek(fd, offset, os.SEEK_SET)
        try:
            return os.read(fd, size)
        finally:
            os.lseek(fd, end, os.SEEK_SET)


_REDIRECT = _SharedRedirect()


def _redirect() -> _SharedRedirect:
    """This process's redirection (a forked child starts its own: it shares nothing of its parent's)."""
    global _REDIRECT
    if _REDIRECT.pid != os.getpid():
        _REDIRECT = _SharedRedirect()
    return _REDIRECT


@contextlib.contextmanager
def capture_native_stderr(*, alone: bool = False) -> Iterator[NativeOutput]:
    """Redirect file descriptor 2 while the block runs; yields a :class:`NativeOutput`.

    Native decoders print warnings straight to descriptor 2 (``libpng warning: iCCP: ...``,
    ``[ WARN:0] global loadsave.cpp ...``, ffmpeg's ``moov atom not found``); inside this block
    they are captured instead, and a reader may put the first line into its one-line error.
    Python code inside the block must not print to stderr.

    Several threads may capture at once (``prepare --workers N`` decodes in threads): they share
    one redirection, and a block's text may then hold another thread's output too
    (:attr:`NativeOutput.shared`). A block with ``alone`` runs while no other capture does, so
    its text is its own (a failed decode run again to name its own complaint).
    """
    out = NativeOutput()
    redirect = _redirect()
    token = redirect.enter(alone)
    try:
        yield out
    finally:
        redirect.leave(token, out)
