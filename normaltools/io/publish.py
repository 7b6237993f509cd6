"""Publishing output files: staged in the target folder, verified, then put in place in one step.

Every writer of the package (images, cube maps, meshes) goes through this module, so that a write
that did not complete is never reported as done and never replaces a good file:

1. **Stage.** The bytes go to a temporary file in the target's own folder (same file system, so
   the final step is a rename or a link, never a copy). On Linux it is an anonymous ``O_TMPFILE``
   inode: it has no name until it is published, so nothing outlives the process, even after
   ``SIGKILL``. Elsewhere (or where the file system refuses ``O_TMPFILE``) it is a hidden file
   named ``TEMPORARY_PREFIX`` + 8 random hex digits, short whatever the target's name (a valid
   255-byte name stays writable); ``is_temporary_name`` recognises it so that folder scans skip it.
2. **Verify.** Every write's result is checked (short writes are continued, errors raised), the
   file is ``fsync``-ed, its size on disk must equal the bytes produced, and writers that do not
   report their errors (OpenImageIO's PNG writer ignores a full disk) read the file back.
3. **Publish.** Without ``overwrite`` the file is linked under the target name with a primitive
   that refuses an existing name (``linkat``), so a file that appeared while the output was being
   computed is never replaced; with ``overwrite`` it is renamed over the target (``os.replace``).
   Then the folder is ``fsync``-ed.

A ``Transaction`` holds several staged files (the six faces of a cube map, a mesh and its
undisplaced twin): all are verified before the first is published, and if a later one cannot be
published the ones already published are rolled back (a replaced file is restored from a hard
link kept until the transaction ends), so a command writes all of its outputs or none.

A folder output (a zarr store, whose chunks a cluster's workers write as files of their own) goes
through ``staged_folder``: the same three steps on a hidden folder named like a temporary file,
beside the target. It cannot be anonymous, so a process killed mid-way (SIGKILL, a power cut)
leaves that hidden folder (``is_temporary_name`` says so); the target name never shows a partial
store. Its writer holds an ``flock`` on it while it lives (the kernel drops the lock when the
process dies, however it dies), so the next ``staged_folder`` in that folder removes every hidden
folder of ours that nobody holds and that is older than ``ORPHAN_AGE`` seconds (younger ones may
belong to a writer between its ``mkdir`` and its lock).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import os
import secrets
import sys
import time
from pathlib import Path

from ..errors import ImageFileError, NormaltoolsError

__all__ = [
    "TEMPORARY_PREFIX",
    "USE_O_TMPFILE",
    "OutputExistsError",
    "is_temporary_name",
    "StagedFile",
    "Transaction",
    "publication",
    "staged_folder",
    "ORPHAN_AGE",
    "remove_orphaned_folders",
]

#: The start of every temporary name (hidden on POSIX; short, so long target names still fit).
TEMPORARY_PREFIX = ".nt~"
#: Seconds after which a staged folder that no live process holds is an orphan (module docstring).
ORPHAN_AGE = 60.0
#: Whether to try ``O_TMPFILE`` (Linux) before named temporaries; tests turn it off to exercise
#: the named path.
USE_O_TMPFILE = True

_umask = os.umask(0)
os.umask(_umask)


class OutputExistsError(ImageFileError):
    """The output name exists at publication time and overwriting was not asked for."""


def is_temporary_name(name) -> bool:
    """Whether a file name is one of this module's temporaries (folder scans skip these).

    Parameters
    ----------
    name : str
        A file name (no folder).

    Returns
    -------
    bool
    """
    return os.fsdecode(os.path.basename(os.fspath(name))).startswith(TEMPORARY_PREFIX)


def _message(error: OSError) -> str:
    return error.strerror or str(error)


class StagedFile:
    """One output being written: an open temporary file in the target's folder.

    Write bytes with ``write`` (each result checked, counted for the size check), or let a
    library that opens files by name write to ``path`` and give a ``verify`` callable that
    reads the file back. Created by ``Transaction.stage``.
    """

    def __init__(self, target: Path, *, overwrite: bool, folder_fd: int, fd: int, name: str | None):
        self.target = target
        self.overwrite = overwrite
        self.produced = 0  # bytes given to write(); None once something else wrote by name
        self.verify = None  # callable(staged) -> None, raising ImageFileError
        self._folder_fd = folder_fd
        self._fd = fd
        self._name = name  # the temporary's name in the folder, None while anonymous
        self._published = False
        self._backup = None  # the replaced file's hard link, kept until the transaction ends
        self._parked_inode = None  # set once parked: checked, named, its descriptor closed

    @property
    def path(self) -> str:
        """A name by which other libraries can open the temporary for writing or reading."""
        if self._name is None:
            return f"/proc/self/fd/{self._fd}"
        joined = os.path.join(os.fspath(self.target.parent) or ".", self._name)
        try:
            joined.encode("utf-8")
        except UnicodeEncodeError:  # a folder name that is not UTF-8: reach it by its descriptor
            if os.path.isdir("/proc/self/fd"):
                return f"/proc/self/fd/{self._folder_fd}/{self._name}"
        return joined

    def reason(self, message: str | None) -> str:
        """One line for a failure a library reported in its own words: "No space left on device"
        when the file system is full (libraries repeat their write error once per block),
        otherwise the first line of ``message``."""
        try:
            stats = os.fstatvfs(self._fd)
            if stats.f_bavail * stats.f_frsize < 65536:
                return os.strerror(errno.ENOSPC)
        except OSError:
            pass
        lines = (message or "").strip().splitlines()
        return " ".join(lines[0].split()) if lines else "the writer gave no reason"

    def written_by_name(self, verify) -> None:
        """Declare that a library wrote ``path`` itself; ``verify(staged)`` reads it back."""
        self.produced = None
        self.verify = verify

    def write(self, data) -> None:
        """Write all of ``data`` (bytes-like), continuing short writes; OS errors propagate."""
        view = memoryview(data).cast("B")
        assert self.produced is not None, "write() after written_by_name()"
        while len(view):
            count = os.write(self._fd, view)
            if count <= 0:  # no progress without an error: treat as a full disk
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            self.produced += count
            view = view[count:]

    def park(self) -> None:
        """The file is complete: check it now (as the commit would) and close its descriptor,
        keeping it under a hidden temporary name until the transaction publishes or discards it.
        A transaction of many outputs (preview's frames, cube faces) then holds no descriptor
        per file; they kept two each ("Too many open files" at 24 frames under ``ulimit -n 40``)."""
        if self._parked_inode is not None or self._fd < 0:
            return
        self._check()
        if self._name is None:
            self._name = _link_anonymous(self._fd, self._folder_fd)
        self._parked_inode = os.fstat(self._fd).st_ino
        os.close(self._fd)
        self._fd = -1

    # --- the steps of a transaction -------------------------------------------------------------

    def _check(self) -> None:
        if self._parked_inode is not None:  # checked when it was parked
            return
        os.fsync(self._fd)
        size = os.fstat(self._fd).st_size
        if self.produced is not None and size != self.produced:
            raise ImageFileError(
                f"{self.target}: writing failed (only {size:,} of {self.produced:,} bytes reached the disk)"
            )
        if self.verify is not None:
            self.verify(self)
        if self._name is not None:  # named temporaries are created 0600
            os.fchmod(self._fd, 0o666 & ~_umask)

    def _publish(self) -> None:
        name = self.target.name
        if self.overwrite:
            if self._name is None:  # an anonymous file needs a name to be renamed over the target
                self._name = _link_anonymous(self._fd, self._folder_fd)
            self._backup = _hard_link_backup(name, self._folder_fd)
            os.replace(self._name, name, src_dir_fd=self._folder_fd, dst_dir_fd=self._folder_fd)
            self._name = None
        elif self._name is None:
            os.link(f"/proc/self/fd/{self._fd}", name, dst_dir_fd=self._folder_fd, follow_symlinks=True)
        else:
            _rename_no_replace(self._name, name, self._folder_fd)
            self._name = None
        self._published = True

    def _roll_back(self) -> None:
        """Undo ``_publish``: put back the replaced file, or remove the new one."""
        if not self._published:
            return
        name = self.target.name
        with contextlib.suppress(OSError):
            if self._backup is not None:
                os.replace(self._backup, name, src_dir_fd=self._folder_fd, dst_dir_fd=self._folder_fd)
                self._backup = None
            elif os.stat(name, dir_fd=self._folder_fd, follow_symlinks=False).st_ino == self._inode():
                os.unlink(name, dir_fd=self._folder_fd)
        self._published = False

    def _inode(self) -> int:
        return self._parked_inode if self._parked_inode is not None else os.fstat(self._fd).st_ino

    def _close(self) -> None:
        """Remove what is left of the temporary and its backup, close the file's descriptor (the
        folder's belongs to the transaction)."""
        for name in (self._name, self._backup):
            if name is not None:
                with contextlib.suppress(OSError):
                    os.unlink(name, dir_fd=self._folder_fd)
        self._name = self._backup = None
        if self._fd >= 0:
            with contextlib.suppress(OSError):
                os.close(self._fd)
        self._fd = self._folder_fd = -1


class Transaction:
    """Outputs published together or not at all; see ``publication``."""

    def __init__(self):
        self._staged: list[StagedFile] = []
        self._folders: dict[str, int] = {}  # one descriptor per target folder, shared by its files
        self._finished = False

    def stage(self, target, *, overwrite: bool = True) -> StagedFile:
        """Open a temporary file for ``target`` in its folder.

        Parameters
        ----------
        target : str or os.PathLike
        overwrite : bool
            Replace ``target`` if it exists at publication; otherwise publication fails with
            ``OutputExistsError`` and the existing file is left as it is.
        """
        if self._finished:
            raise RuntimeError("this transaction is already finished")
        target = Path(target)
        folder = os.fspath(target.parent) or "."
        folder_fd = self._folders.get(folder)
        if folder_fd is None:
            folder_fd = self._folders[folder] = _open_folder(target)
        try:
            fd, name = _open_temporary(folder, folder_fd)
        except OSError as error:
            raise ImageFileError(f"{target}: cannot write ({_message(error)})") from error
        staged = StagedFile(target, overwrite=overwrite, folder_fd=folder_fd, fd=fd, name=name)
        self._staged.append(staged)
        return staged

    def commit(self) -> None:
        """Verify every staged file, then publish them all; on any failure publish none."""
        if self._finished:
            return
        current = None
        try:
            for current in self._staged:
                current._check()
            for current in self._staged:
                current._publish()
            for folder_fd in {s._folder_fd: None for s in self._staged}:
                with contextlib.suppress(OSError):  # some file systems cannot fsync a folder
                    os.fsync(folder_fd)
        except BaseException as error:
            for staged in reversed(self._staged):
                staged._roll_back()
            self.abort()
            if isinstance(error, OSError) and not isinstance(error, NormaltoolsError):
                target = current.target if current is not None else "output"
                if error.errno == errno.EEXIST:
                    raise OutputExistsError(
                        f"{target}: a file of this name appeared while the output was being written; "
                        "it was left as it is (add --overwrite to replace it)"
                    ) from None
                raise ImageFileError(f"{target}: writing failed ({_message(error)})") from error
            raise
        self._finish()

    def abort(self) -> None:
        """Discard every staged file (nothing published stays published)."""
        if self._finished:
            return
        for staged in reversed(self._staged):
            staged._roll_back()
        self._finish()

    def _finish(self) -> None:
        for staged in self._staged:
            staged._close()
        for folder_fd in self._folders.values():
            with contextlib.suppress(OSError):
                os.close(folder_fd)
        self._folders.clear()
        self._finished = True


@contextlib.contextmanager
def publication(transaction: Transaction | None = None):
    """A transaction committed when the block ends, aborted if it raises.

    With ``transaction`` given (a writer called inside a larger transaction), that transaction is
    yielded as it is and its owner commits it.

    Parameters
    ----------
    transaction : Transaction, optional
        The larger transaction.

    Yields
    ------
    Transaction
    """
    if transaction is not None:
        yield transaction
        return
    transaction = Transaction()
    try:
        yield transaction
        transaction.commit()
    except BaseException as error:  # a signal may arrive anywhere, commit() included
        transaction.abort()
        if isinstance(error, OSError) and not isinstance(error, NormaltoolsError):
            target = transaction._staged[-1].target if transaction._staged else "output"
            raise ImageFileError(f"{target}: writing failed ({_message(error)})") from error
        raise


# --- operating system primitives ----------------------------------------------------------------


def _open_folder(target: Path) -> int:
    """A descriptor of ``target``'s folder, where its temporary is made and published."""
    try:
        return os.open(os.fspath(target.parent) or ".", os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError as error:
        raise ImageFileError(f"{target}: cannot write ({_message(error)})") from error


def _open_temporary(folder: str, folder_fd: int) -> tuple[int, str | None]:
    flag = getattr(os, "O_TMPFILE", None)
    # Libraries that open files by name reach an anonymous file through /proc/self/fd.
    if USE_O_TMPFILE and flag is not None and sys.platform.startswith("linux") and os.path.isdir("/proc/self/fd"):
        try:
            return os.open(folder, flag | os.O_RDWR, 0o666), None
        except OSError as error:
            # EOPNOTSUPP/EISDIR/EINVAL: this file system or kernel has no O_TMPFILE; other
            # errors (no permission, no space) would fail for a named file too.
            if error.errno not in (errno.EOPNOTSUPP, errno.EISDIR, errno.EINVAL, errno.ENOENT):
                raise
    return _create_named(folder_fd, 0o600)


def _create_named(folder_fd: int, mode: int) -> tuple[int, str]:
    for _ in range(100):
        name = TEMPORARY_PREFIX + secrets.token_hex(4)
        try:
            return os.open(name, os.O_RDWR | os.O_CREAT | os.O_EXCL, mode, dir_fd=folder_fd), name
        except FileExistsError:
            continue
    raise OSError(errno.EEXIST, "no free temporary name")


def _free_name(folder_fd: int) -> str:
    while True:
        name = TEMPORARY_PREFIX + secrets.token_hex(4)
        try:
            os.stat(name, dir_fd=folder_fd, follow_symlinks=False)
        except FileNotFoundError:
            return name


def _link_anonymous(fd: int, folder_fd: int) -> str:
    """Give an ``O_TMPFILE`` inode a temporary name (for ``os.replace``)."""
    for _ in range(100):
        name = _free_name(folder_fd)
        try:
            os.link(f"/proc/self/fd/{fd}", name, dst_dir_fd=folder_fd, follow_symlinks=True)
            return name
        except FileExistsError:
            continue
    raise OSError(errno.EEXIST, "no free temporary name")


def _hard_link_backup(name: str, folder_fd: int) -> str | None:
    """A second name for the file about to be replaced, for a rollback; None if there is none
    (or the file system has no hard links, in which case a rollback removes the new file)."""
    try:
        os.stat(name, dir_fd=folder_fd, follow_symlinks=False)
    except FileNotFoundError:
        return None
    for _ in range(100):
        backup = _free_name(folder_fd)
        try:
            os.link(name, backup, src_dir_fd=folder_fd, dst_dir_fd=folder_fd, follow_symlinks=False)
            return backup
        except FileExistsError:
            continue
        except OSError:
            return None
    return None


_RENAME_NOREPLACE = 1
_RENAME_EXCHANGE = 2


def _rename_no_replace(source: str, target: str, folder_fd: int) -> None:
    """Rename ``source`` to ``target`` in one folder, failing with EEXIST if ``target`` exists."""
    try:
        os.link(source, target, src_dir_fd=folder_fd, dst_dir_fd=folder_fd, follow_symlinks=False)
    except FileExistsError:
        raise
    except OSError as error:  # no hard links here (FAT, some network file systems)
        if not _renameat2(source, target, folder_fd, error):
            # Last resort where neither primitive exists: check, then rename (a narrow race).
            try:
                os.stat(target, dir_fd=folder_fd, follow_symlinks=False)
            except FileNotFoundError:
                os.rename(source, target, src_dir_fd=folder_fd, dst_dir_fd=folder_fd)
                return
            raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST), target) from None
        return
    os.unlink(source, dir_fd=folder_fd)


def _renameat2(
    source: str, target: str, folder_fd: int, cause: OSError | None = None, flags: int = _RENAME_NOREPLACE
) -> bool:
    """``renameat2(flags)`` through libc (RENAME_NOREPLACE by default); False where it does not exist."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        function = libc.renameat2
    except (OSError, AttributeError):
        return False
    function.argtypes = (ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint)
    if function(folder_fd, os.fsencode(source), folder_fd, os.fsencode(target), flags) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), target)


# --- folder outputs ------------------------------------------------------------------------------


@contextlib.contextmanager
def staged_folder(target, *, overwrite: bool = True):
    """A folder output (a zarr store) written under a temporary name, published when complete.

    Yields the path of an empty hidden folder beside ``target`` (``TEMPORARY_PREFIX`` + 8 hex
    digits; other processes, a cluster's workers, may write into it by that path). When the block
    ends without an error, every file and folder in it is ``fsync``-ed and it takes the target
    name in one step: ``renameat2(RENAME_NOREPLACE)`` without ``overwrite`` (an existing target,
    even one that appeared meanwhile, is kept and ``OutputExistsError`` raised); with
    ``overwrite``, ``renameat2(RENAME_EXCHANGE)`` swaps it with an existing target, whose old
    contents are then removed (where the system has no exchange: the old one is renamed aside
    first, and put back if the second rename fails). If the block raises, the folder is removed
    and the target is left as it was.
    """
    import shutil

    target = Path(target)
    folder_fd = _open_folder(target)
    name = None
    held = -1
    try:
        remove_orphaned_folders(folder_fd)
        try:
            name = _make_folder(folder_fd)
            held = os.open(name, os.O_RDONLY | os.O_DIRECTORY, dir_fd=folder_fd)
            fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)  # ours until we publish or die
        except OSError as error:
            raise ImageFileError(f"{target}: cannot write ({_message(error)})") from error
        staged = target.parent / name
        yield staged
        try:
            _fsync_tree(staged)
            _publish_folder(name, target.name, folder_fd, overwrite)
            name = None
            with contextlib.suppress(OSError):
                os.fsync(folder_fd)
        except FileExistsError:
            raise OutputExistsError(
                f"{target}: a file of this name appeared while the output was being "
                "written; it was left as it is (add --overwrite to replace it)"
            ) from None
        except OSError as error:
            raise ImageFileError(f"{target}: writing failed ({_message(error)})") from error
    finally:
        if name is not None:
            shutil.rmtree(name, dir_fd=folder_fd, ignore_errors=True)
        if held >= 0:
            os.close(held)
        os.close(folder_fd)


def remove_orphaned_folders(folder_fd: int, *, age: float | None = None) -> list[str]:
    """Remove the staged folders (``TEMPORARY_PREFIX`` names) in the folder ``folder_fd`` that no
    process holds (their writer died: a lock on a folder ends with its process) and that are older
    than ``age`` seconds (``ORPHAN_AGE``); returns their names. Failures are ignored: an orphan
    left is only a hidden folder, as before."""
    import shutil

    age = ORPHAN_AGE if age is None else age
    removed = []
    try:
        names = [entry for entry in os.listdir(folder_fd) if is_temporary_name(entry)]
    except OSError:
        return removed
    for name in names:
        try:
            fd = os.open(name, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW, dir_fd=folder_fd)
        except OSError:
            continue  # a temporary file, a link, or gone meanwhile
        try:
            if time.time() - os.fstat(fd).st_mtime < age:
                continue
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # BlockingIOError: a live writer holds it
            shutil.rmtree(name, dir_fd=folder_fd, ignore_errors=True)
            removed.append(name)
        except OSError:
            continue
        finally:
            os.close(fd)
    return removed


def _make_folder(folder_fd: int) -> str:
    for _ in range(100):
        name = TEMPORARY_PREFIX + secrets.token_hex(4)
        try:
            os.mkdir(name, 0o777, dir_fd=folder_fd)
            return name
        except FileExistsError:
            continue
    raise OSError(errno.EEXIST, "no free temporary name")


def _fsync_tree(folder: Path) -> None:
    """``fsync`` every file under ``folder``, then every folder, deepest first."""
    for root, _, files in os.walk(folder, topdown=False):
        for file in files:
            fd = os.open(os.path.join(root, file), os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        fd = os.open(root, os.O_RDONLY)
        try:
            with contextlib.suppress(OSError):  # some file systems cannot fsync a folder
                os.fsync(fd)
        finally:
            os.close(fd)


def _remove(name: str, folder_fd: int) -> None:
    """Remove a replaced output, a folder or a file."""
    import shutil
    import stat

    if stat.S_ISDIR(os.stat(name, dir_fd=folder_fd, follow_symlinks=False).st_mode):
        shutil.rmtree(name, dir_fd=folder_fd)
    else:
        os.unlink(name, dir_fd=folder_fd)


def _publish_folder(name: str, target: str, folder_fd: int, overwrite: bool) -> None:
    if not overwrite:
        _rename_no_replace(name, target, folder_fd)
        return
    try:
        os.stat(target, dir_fd=folder_fd, follow_symlinks=False)
    except FileNotFoundError:
        _rename_no_replace(name, target, folder_fd)
        return
    if _renameat2(name, target, folder_fd, flags=_RENAME_EXCHANGE):  # name now holds the old one
        with contextlib.suppress(OSError):
            _remove(name, folder_fd)
        return
    aside = _free_name(folder_fd)
    os.rename(target, aside, src_dir_fd=folder_fd, dst_dir_fd=folder_fd)
    try:
        os.rename(name, target, src_dir_fd=folder_fd, dst_dir_fd=folder_fd)
    except BaseException:
        os.rename(aside, target, src_dir_fd=folder_fd, dst_dir_fd=folder_fd)
        raise
    with contextlib.suppress(OSError):
        _remove(aside, folder_fd)
