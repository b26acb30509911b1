"""Atomic file output: write to a temporary file in the target's directory, then rename.

A reader (or a resumed sweep) sees either the old file or the whole new one, never a part;
if anything fails, the temporary file is removed and the target is untouched.
"""
import contextlib
import os
import tempfile
from pathlib import Path


def _umask():
    m = os.umask(0)
    os.umask(m)
    return m


@contextlib.contextmanager
def atomic_path(path, suffix=".tmp"):
    """Yield a temporary path beside `path`; on success it replaces `path` (made readable as
    an ordinary new file would be, per the umask)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=suffix)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_text(path, newline=None):
    """Yield a text file to write; it is flushed, fsynced and renamed onto `path`."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline=newline) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
