"""Writing a file so that it is either the old one or the whole new one, never half of either.

Every output pdmap writes (maps, figures, tables, datasets, recording
metadata, Rerun logs) goes through here: the content goes to a temporary file
in the target's folder, is flushed to disk, and is renamed over the target
(``os.replace`` is atomic within one file system). A full disk, an
interrupt or a second run writing the same file at the same time leave the
previous file intact, and no temporary file behind.
"""

from __future__ import annotations

import glob
import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO


def temporary_beside(path: Path, suffix: str = ".tmp") -> Path:
    """A new, empty, hidden file in ``path``'s folder (created with the folder if needed).

    Its name carries this process's id, ``.<name>.<pid>.<random><suffix>``: the
    temporaries that a killed process (SIGKILL, a power cut) left beside the same
    target are removed here, and only theirs.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_orphans(path, suffix)
    handle, name = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.name}.{os.getpid()}.", suffix=suffix
    )
    try:
        os.fchmod(handle, 0o666 & ~_umask())  # mkstemp's 0600 would outlive the rename
    finally:
        os.close(handle)
    return Path(name)


def remove_orphans(path: Path, suffix: str = ".tmp") -> list[Path]:
    """Remove the temporaries of ``path`` whose writing process no longer runs; returns them."""
    removed = []
    for candidate in path.parent.glob(f".{glob.escape(path.name)}.*{suffix}"):
        pid = candidate.name[len(path.name) + 2 :].split(".", 1)[0]
        if pid.isdigit() and not _running(int(pid)):
            candidate.unlink(missing_ok=True)
            removed.append(candidate)
    return removed


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: running
        return True
    return True


def _umask() -> int:
    """The process's umask (read by setting it, and setting it back at once)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextmanager
def replacing(path: str | Path, mode: str = "w", **open_options) -> Iterator[IO]:
    """Open a stream whose content replaces ``path`` when the block ends without an error.

    ``mode`` is ``"w"`` (text; ``open_options`` such as ``newline=""`` apply) or ``"wb"``.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    temporary = temporary_beside(path)
    try:
        with temporary.open(mode, **open_options) as stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def write_text(path: str | Path, text: str) -> None:
    """Replace ``path`` with ``text`` atomically (newlines written as given)."""
    with replacing(path, "w", newline="") as stream:
        stream.write(text)


def write_json(path: str | Path, content: object) -> None:
    """Replace ``path`` with ``content`` as indented JSON, atomically."""
    write_text(path, json.dumps(content, indent=2) + "\n")
