"""Write files whole or not at all: a temporary file beside the target, then
`os.replace`; and the rules an output path must pass before any work starts.

Every file jslew writes goes through [`atomic_path`][] (or [`atomic_paths`][] for
a set written together), so a reader sees the old file or the whole new one and a
failed write leaves the target as it was. Missing parent folders of a target are
made by the write (not by the check: a refused command creates nothing, and a
failed write removes the folders it made). An output never replaces a folder,
and a command that writes into a folder writes only its own files there
([`check_folder_target`][]).
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterable, Iterator, Sequence

from .._exceptions import InvalidInput, JslewError

__all__ = [
    "atomic_path",
    "atomic_paths",
    "check_file_target",
    "check_folder_target",
    "save_figure",
    "write_bytes",
    "write_json",
    "write_text",
]


class _WriteError(JslewError, OSError):
    """A failed write, its message naming the target (never a temporary name)."""


def _named(e: OSError, tmp: str | None, path: str) -> _WriteError:
    if isinstance(e, _WriteError):  # from a nested write into our temporary
        return _WriteError(str(e).replace(tmp, path) if tmp else str(e))
    reason = e.strerror or (str(e).replace(tmp, path) if tmp else str(e))
    return _WriteError(f"cannot write {path}: {reason}")


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = "") -> Iterator[str]:
    """Yield a temporary path in `path`'s folder; on success rename it to `path`,
    on any error delete it (the old file, if any, is kept).

    Missing parent folders are made (and removed again, if still empty, when the
    write fails). An `OSError` from the folder, the temporary file, the rename, or
    the caller's writing to the temporary file is raised again as an `OSError`
    whose message names `path`, never the temporary name.
    """
    path = os.fspath(path)
    target = os.path.abspath(path)  # as the folder is made: `a/../b` is `b`
    folder, name = os.path.split(target)
    made = []  # the folders made here, innermost first: removed again on failure
    probe = folder
    while not os.path.lexists(probe) and os.path.dirname(probe) != probe:
        made.append(probe)
        probe = os.path.dirname(probe)
    tmp = None
    try:
        try:
            os.makedirs(folder, exist_ok=True)
            fd, tmp = tempfile.mkstemp(
                prefix=f".{name}.", suffix=suffix or os.path.splitext(name)[1], dir=folder
            )
            os.close(fd)
        except OSError as e:
            raise _named(e, tmp, path) from e
        try:
            yield tmp
        except OSError as e:
            if e.filename == tmp or tmp in str(e):  # a write to our temporary failed
                raise _named(e, tmp, path) from e
            raise
        try:  # the old file's mode, or what a new file gets (mkstemp makes 0600)
            try:
                mode = os.stat(target).st_mode & 0o7777
            except FileNotFoundError:
                umask = os.umask(0)
                os.umask(umask)
                mode = 0o666 & ~umask
            os.chmod(tmp, mode)
            os.replace(tmp, target)
        except OSError as e:
            raise _named(e, tmp, path) from e
    except BaseException:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.remove(tmp)
        for d in made:
            with contextlib.suppress(OSError):
                os.rmdir(d)  # only if still empty
        raise


@contextlib.contextmanager
def atomic_paths(paths: Sequence[str | os.PathLike]) -> Iterator[list[str]]:
    """[`atomic_path`][] for several files written together: yield one temporary
    path per target; only when every one has been written are they renamed into
    place (an error while writing renames none, and deletes every temporary)."""
    with contextlib.ExitStack() as stack:
        yield [stack.enter_context(atomic_path(p)) for p in paths]


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write `data`, atomically, flushed to disk before the rename."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def write_json(path: str | os.PathLike, obj) -> None:
    """Write `obj` as indented JSON, atomically."""
    with atomic_path(path, ".json") as tmp, open(tmp, "w") as f:
        json.dump(obj, f, indent=2, allow_nan=False)
        f.write("\n")


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write `text`, atomically."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as f:
        f.write(text)


def save_figure(
    fig, path: str | os.PathLike, *, dpi: int = 120, bbox_inches: str | None = "tight"
) -> None:
    """Save a matplotlib figure atomically (format from the path's suffix, PNG
    without one)."""
    fmt = os.path.splitext(os.fspath(path))[1].lstrip(".").lower() or "png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi, bbox_inches=bbox_inches)


# -- the checks made before any work ------------------------------------------------


def _creatable_folder(folder: str) -> None:
    """Raise `ValueError` unless `folder` is a writable folder or can be made (its
    nearest existing ancestor is a writable folder). Walked as `atomic_path`
    makes it: on the absolute, normalised path."""
    probe = os.path.abspath(folder)
    while not os.path.lexists(probe):
        parent = os.path.dirname(probe)
        if parent == probe:
            break
        probe = parent
    if not os.path.isdir(probe):
        if probe == os.path.abspath(folder):
            raise InvalidInput(f"{folder} exists and is not a folder")
        raise InvalidInput(f"{probe} is not a folder, so the folder {folder} cannot be made")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InvalidInput(f"folder {probe} is not writable")


def check_file_target(path: str | os.PathLike) -> None:
    """Refuse, before any work, an output file that could not be written.

    A target may be a new file (missing parent folders are created when it is
    written) or an existing regular file (replaced whole when the command
    succeeds).

    **Raises:**

    `ValueError` (one line, naming `path`) if `path` is empty, is a folder, is
    something other than a regular file (a device, a pipe, a broken link), or
    lies in a folder that is not writable or cannot be made.
    """
    path = os.fspath(path)
    if not path:
        raise InvalidInput("the output file name is empty")
    target = os.path.abspath(path)
    if os.path.isdir(target):
        raise InvalidInput(f"{path} is a folder; give a file name")
    if os.path.lexists(target) and not os.path.isfile(target):
        raise InvalidInput(f"{path} exists and is not a regular file; give another name")
    try:
        _creatable_folder(os.path.dirname(path) or os.curdir)
    except ValueError as e:
        raise InvalidInput(f"{path}: {e}") from None


def check_folder_target(path: str | os.PathLike, owned: Iterable[str] = ()) -> None:
    """Refuse, before any work, an output folder that could not be written.

    A target may be a new folder (made when the first file is written, with its
    parents) or an existing one; into an existing folder a command writes only
    the files it owns, `owned` (paths relative to the folder; a trailing `/`
    marks a sub-folder), and leaves everything else as it was.

    **Raises:**

    `ValueError` (one line, naming `path`) if `path` is empty, is a file (or
    anything but a folder), is not writable or cannot be made, or holds a
    folder where the command writes a file (or a file where it makes a folder).
    """
    path = os.fspath(path)
    if not path:
        raise InvalidInput("the output folder name is empty")
    if os.path.lexists(path) and not os.path.isdir(path):
        raise InvalidInput(f"{path} exists and is not a folder; give a folder name")
    if not os.path.isdir(path):
        try:
            _creatable_folder(path)
        except ValueError as e:
            raise InvalidInput(f"{path}: {e}") from None
        return
    if not os.access(path, os.W_OK | os.X_OK):
        raise InvalidInput(f"folder {path} is not writable")
    for item in owned:
        target = os.path.join(path, item.rstrip("/"))
        if item.endswith("/"):
            if os.path.lexists(target) and not os.path.isdir(target):
                raise InvalidInput(f"{target} is a file where this command makes a folder")
        elif os.path.isdir(target) or (os.path.lexists(target) and not os.path.isfile(target)):
            raise InvalidInput(f"{target} is not a regular file; this command writes a file there")
