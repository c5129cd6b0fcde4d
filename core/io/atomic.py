"""Atomic file writes: temporary file beside the target, fsync, then replace.

A crash at any moment leaves either the old file or the new one, whole.
"""

from __future__ import annotations

import glob
import os
import secrets
import shutil
import tempfile
import time
from pathlib import Path


def atomic_write_bytes(path: str | Path, data: bytes, keep_backup: bool = False) -> None:
    """Write ``data`` to ``path`` atomically.

    Parameters
    ----------
    path : str or Path
    data : bytes
    keep_backup : bool
        If true and ``path`` exists, its previous content is kept as ``path + '.bak'``
        (hard link or copy made before the replace, itself atomic).
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        # the temporary's random name means nothing to the user: name the target and why
        raise type(exc)(exc.errno, output_folder_problem(path) or exc.strerror, str(path)) from None
    try:
        # mkstemp makes the file 0600; give it the mode the target has (or would get).
        os.chmod(tmp, _target_mode(path))
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        if keep_backup and path.exists():
            _replace_backup(path, directory)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    _fsync_dir(directory)


def output_folder_problem(path: str | Path) -> str | None:
    """Why a file could not be written at ``path`` (its folder is missing or read-only), or None.

    For checks made before long work (a recording, a show), so the work is not done for nothing.
    """
    folder = Path(path).expanduser().parent
    if not folder.is_dir():
        return f"the folder {str(folder)!r} does not exist"
    if not os.access(folder, os.W_OK):
        return f"the folder {str(folder)!r} is not writable"
    return None


def atomic_write_text(path: str | Path, text: str, keep_backup: bool = False) -> None:
    """Text (UTF-8) version of :func:`atomic_write_bytes`."""
    atomic_write_bytes(path, text.encode("utf-8"), keep_backup=keep_backup)


def _fsync_dir(directory: Path) -> None:
    # The rename is durable only once the directory entry is on disk.
    try:
        dfd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dfd)
    except OSError:
        pass
    finally:
        os.close(dfd)


def _target_mode(path: Path) -> int:
    try:
        return path.stat().st_mode & 0o7777
    except OSError:
        pass
    try:  # the umask can only be read without changing it through /proc (Linux)
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    return 0o644


def _replace_backup(path: Path, directory: Path) -> None:
    """Make ``path + '.bak'`` a copy of ``path`` through a uniquely named temporary.

    The temporary's name is unique (two savers, even ones that ignore the
    library lock, never share one); a hard link costs nothing, file systems
    without links (FAT, some network shares) get a copy, fsynced so the backup
    is as durable as the file.
    """
    bak = path.with_name(path.name + ".bak")
    for _ in range(100):
        bak_tmp = directory / f".{path.name}.bak.{secrets.token_hex(6)}.tmp"
        try:
            os.link(path, bak_tmp)
            break
        except FileExistsError:
            continue
        except OSError:
            fd, name = tempfile.mkstemp(prefix=f".{path.name}.bak.", suffix=".tmp", dir=directory)
            os.close(fd)
            bak_tmp = Path(name)
            try:
                shutil.copyfile(path, bak_tmp)
                with open(bak_tmp, "rb+") as fh:
                    os.fsync(fh.fileno())
            except BaseException:
                _unlink_quietly(bak_tmp)
                raise
            break
    else:  # pragma: no cover - 100 collisions of 48 random bits
        raise FileExistsError(f"no free temporary name for the backup of {path}")
    try:
        os.replace(bak_tmp, bak)
    finally:
        # Normally gone by now; but a rename onto another link of the same inode (a concurrent
        # writer just backed up the same file) does nothing and leaves the temporary behind.
        _unlink_quietly(bak_tmp)


def _unlink_quietly(path: str | Path) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


def remove_stale_temporaries(path: str | Path, older_than_s: float = 60.0) -> list[Path]:
    """Delete temporary files a killed writer of ``path`` left behind.

    Only files named like this module's temporaries for ``path``
    (``.NAME.*.tmp``) and older than ``older_than_s`` are removed, so a writer
    that is running right now is not disturbed.

    Returns
    -------
    list of Path
        The files removed.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    removed = []
    now = time.time()
    try:
        candidates = list(directory.glob(f".{glob.escape(path.name)}.*.tmp"))
    except OSError:
        return removed
    for candidate in candidates:
        try:
            if now - candidate.stat().st_mtime >= older_than_s:
                candidate.unlink()
                removed.append(candidate)
        except OSError:
            continue
    return removed
