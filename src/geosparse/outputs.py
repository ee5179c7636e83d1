"""The outputs of one command: checked together before any work, written together or not at all.

An :class:`OutputSet` is told every input and every output of a command up front::

    outputs = OutputSet()
    outputs.input(depth_path, "--depth")
    out = outputs.file(out_path, "--out", suffixes=(".npy", ".png"))
    preview = outputs.file(preview_path, "--preview", suffixes=(".png",))
    outputs.check()                      # before any computing
    ...                                  # compute
    with outputs.commit() as staged:     # write every output to staged[...]
        save_depth(staged[out], depth)
        save_preview_png(staged[preview], ...)

:meth:`OutputSet.check` raises :class:`~geosparse.errors.OutputPathError` unless every output

- has an allowed suffix,
- is distinct from every other output and from every input (paths compared after resolving
  symlinks, and as files, so a hard link or a symlink to an input counts as that input),
- is not an existing folder where a file is wanted, nor an existing file (or a device such as
  ``/dev/null``) where a folder or a regular file is wanted,
- lies below a folder that exists (missing sub-folders are created) and that accepts new files
  (tried by creating and removing a temporary file, so read-only mounts are caught too).

:meth:`OutputSet.commit` hands out, for each file output, a temporary file in the target's
folder; when the block ends without an error it renames every temporary file onto its target.
On an error in the block every temporary file is removed, and so are the folders the commit
created if they are still empty; nothing is left. A rename that fails part way undoes the
renames already done (an overwritten file comes back from a hard-link backup taken just before).
What remains is the moment between two renames: a process killed there (SIGKILL, power loss)
leaves some outputs new and the others old, with hidden ``.NAME.*`` temporary files beside
them. Folder outputs (an evaluation folder) are created by the commit and filled by the block;
they are removed again only if the block fails and they are still empty.

:func:`exclusive` keeps a second run of a resumable command out of an output folder while
the first one writes into it.

A folder output may name its ``owner``, the command whose folder it is (``evaluate``,
``train``, ...). The commit records it in the folder's :data:`OWNER_FILE`, and :meth:`OutputSet.check`
refuses a folder that another command owns: recorded so, or, in a folder written before owners
were recorded, holding a file only that command writes (:data:`OWNER_SIGNATURES`). So one
command's resume never replaces another's ``run.json`` or mixes its records into it.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import secrets
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from .errors import ConfigError, OutputPathError

__all__ = [
    "Output",
    "OutputSet",
    "Staging",
    "exclusive",
    "LOCK_FILE",
    "OWNER_FILE",
    "OWNER_SIGNATURES",
    "folder_owner",
]

FILE, FOLDER = "file", "folder"
#: The lock file of :func:`exclusive` in an output folder.
LOCK_FILE = ".lock"
#: The file of an output folder naming the command that owns it (JSON ``{"owner": "train"}``).
OWNER_FILE = ".geosparse-owner.json"
#: Files that only one owner writes: how a folder from before :data:`OWNER_FILE` is recognised.
OWNER_SIGNATURES = {
    "evaluate": ("results.jsonl",),
    "sample-dataset": ("samples.jsonl",),
    "train": ("last.safetensors", "best.safetensors", "train.csv"),
}
#: Longest file name (bytes) of the usual file systems (ext4, XFS, APFS, NTFS).
_NAME_MAX = 255
_UMASK = os.umask(0)
os.umask(_UMASK)


@dataclass(frozen=True)
class Output:
    """One output: its path, how the user named it (``--out``), ``file`` or ``folder``."""

    path: Path
    what: str
    kind: str
    suffixes: tuple[str, ...] = ()
    owner: str | None = None

    def describe(self) -> str:
        return f"{self.what} {self.path}"


class Staging:
    """Where the block of :meth:`OutputSet.commit` writes: ``staged[output]`` is a path.

    For a file output it is a fresh empty temporary file beside the target (same suffix); an
    output that is never asked for is not written. For a folder output it is the folder itself,
    created if missing.
    """

    def __init__(self) -> None:
        self.temps: dict[Output, Path] = {}
        self.created: list[Path] = []
        self.claimed: list[Path] = []

    def __getitem__(self, output: Output) -> Path:
        if output.kind == FOLDER:
            self._make_folders(output.path)
            if output.owner is not None and not (output.path / OWNER_FILE).is_file():
                _write_owner(output.path, output.owner)
                self.claimed.append(output.path / OWNER_FILE)
            return output.path
        if output not in self.temps:
            self._make_folders(output.path.parent)
            fd, tmp = tempfile.mkstemp(
                prefix=f".{output.path.name}.", suffix=output.path.suffix, dir=output.path.parent
            )
            os.close(fd)
            self.temps[output] = Path(tmp)
        return self.temps[output]

    def _make_folders(self, folder: Path) -> None:
        missing = [p for p in (folder, *folder.parents) if not p.exists()]
        for path in reversed(missing):
            path.mkdir()
            self.created.append(path)

    def discard(self) -> None:
        for marker in self.claimed:  # a failed block that wrote nothing there claims no folder
            with contextlib.suppress(OSError):
                if {p.name for p in marker.parent.iterdir()} <= {OWNER_FILE, LOCK_FILE}:
                    marker.unlink()
        for tmp in self.temps.values():
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
        for folder in reversed(self.created):
            with contextlib.suppress(OSError):  # not empty: something else was written there
                folder.rmdir()


class OutputSet:
    """Every input and output of one command (see the module doc)."""

    def __init__(self) -> None:
        self._inputs: list[tuple[Path, str]] = []
        self._outputs: list[Output] = []

    def input(self, path, what: str) -> None:
        """Register an input file or folder (``None``, a value that is no path name, or a path that
        does not exist, is ignored)."""
        if isinstance(path, (str, os.PathLike)) and os.path.exists(path):
            self._inputs.append((Path(path), what))

    def file(self, path, what: str, suffixes: tuple[str, ...] = ()) -> Output:
        """Register an output file; ``suffixes`` (lower case, with the dot) are those allowed."""
        return self._add(Output(Path(path), what, FILE, tuple(suffixes)))

    def folder(self, path, what: str, owner: str | None = None) -> Output:
        """Register an output folder (it may exist already: resumable outputs); ``owner`` names
        the command whose folder it is: one that another command owns is refused."""
        return self._add(Output(Path(path), what, FOLDER, owner=owner))

    def _add(self, output: Output) -> Output:
        self._outputs.append(output)
        return output

    @property
    def outputs(self) -> tuple[Output, ...]:
        return tuple(self._outputs)

    # ------------------------------------------------------------------ checking
    def check(self) -> None:
        """Raise :class:`OutputPathError` unless every output can be written (module doc)."""
        seen: dict[Path, Output] = {}
        for output in self._outputs:
            _check_name(output)
            _check_suffix(output)
            _check_kind(output)
            for path, what in self._inputs:
                if _same(output.path, path):
                    raise OutputPathError(
                        f"{output.describe()} is the input {what} {path}; an output never "
                        "overwrites an input: write it elsewhere"
                    )
            resolved = _resolved(output.path)
            other = seen.get(resolved) or next((o for o in seen.values() if _same(o.path, output.path)), None)
            if other is not None:
                raise OutputPathError(
                    f"{other.what} and {output.what} are both {output.path}; give each output its own path"
                )
            seen[resolved] = output
            _check_writable(output)
            _check_owner(output)

    # ------------------------------------------------------------------ writing
    @contextlib.contextmanager
    def commit(self) -> Iterator[Staging]:
        """Stage every output, then put them all in place, or none (module doc)."""
        staging = Staging()
        try:
            yield staging
            _rename_all(staging.temps)
        except OSError as exc:
            staging.discard()
            output = self._owner(exc, staging)
            if output is None or isinstance(exc, OutputPathError):
                raise
            kept = "" if output.kind == FILE else " (what was finished in it is kept)"
            raise OutputPathError(f"cannot write {output.describe()}: {exc.strerror or exc}{kept}") from None
        except BaseException:
            staging.discard()
            raise

    def _owner(self, exc: OSError, staging: Staging) -> Output | None:
        """The output an OSError is about, from its file names: a target, its temporary file
        (or a writer's own temporary file beside that), else the first output whose folder
        holds the file."""
        names = [_absolute(n) for n in (exc.filename, exc.filename2) if isinstance(n, (str, os.PathLike))]
        for output in self._outputs:
            tmp = staging.temps.get(output)
            for name in names:
                if name == _absolute(output.path) or (
                    tmp is not None and (name == _absolute(tmp) or name.name.startswith(f".{tmp.name}."))
                ):
                    return output
        for output in self._outputs:
            place = _absolute(output.path) if output.kind == FOLDER else _absolute(output.path).parent
            if any(place in n.parents for n in names):
                return output
        return None


def _check_name(output: Output) -> None:
    if "\x00" in str(output.path):
        raise OutputPathError(f"{output.what} {str(output.path)!r} contains a NUL character")
    name, suffix = os.fsencode(output.path.name), os.fsencode(output.path.suffix)
    # a file's longest name is the temporary file of a writer beside the staged one:
    # ".NAME.XXXXXXXX.SUF.XXXXXXXX.SUF"
    extra = 0 if output.kind == FOLDER else 2 * len(suffix) + 20
    if len(name) + extra > _NAME_MAX:
        raise OutputPathError(
            f"{output.what}: the name {output.path.name[:40]}... is too long ({len(name)} bytes); "
            f"keep it under {_NAME_MAX - extra}"
        )


def _check_suffix(output: Output) -> None:
    if output.suffixes and not output.path.name.lower().endswith(output.suffixes):
        raise OutputPathError(
            f"{output.what} {str(output.path)!r} must end with {' or '.join(output.suffixes)}"
        )


def _check_kind(output: Output) -> None:
    path = output.path
    if not os.path.lexists(path):
        return
    if output.kind == FOLDER:
        if not path.is_dir():
            raise OutputPathError(f"{output.describe()} is a file, not a folder; give a folder name")
    elif path.is_dir():
        raise OutputPathError(
            f"{output.describe()} is a folder; give a file name, e.g. "
            f"{path / ('out' + (output.suffixes or ('',))[0])}"
        )
    elif path.exists() and not path.is_file():
        raise OutputPathError(
            f"{output.describe()} is not a regular file (a device or pipe); give a file name"
        )


def folder_owner(folder: Path) -> tuple[str, str] | None:
    """(owner, evidence) of an existing output folder: its :data:`OWNER_FILE`, else a file of
    :data:`OWNER_SIGNATURES`; None for a folder no command owns (or no folder)."""
    folder = Path(folder)
    marker = folder / OWNER_FILE
    if marker.is_file():
        try:
            owner = json.loads(marker.read_text())["owner"]
        except (OSError, ValueError, KeyError, TypeError):
            raise OutputPathError(
                f"{marker} does not name the command that owns {folder}; restore it or use another folder"
            ) from None
        return str(owner), OWNER_FILE
    for owner, names in OWNER_SIGNATURES.items():
        for name in names:
            if (folder / name).is_file():
                return owner, name
    return None


def _check_owner(output: Output) -> None:
    if output.owner is None or output.kind != FOLDER or not output.path.is_dir():
        return
    found = folder_owner(output.path)
    if found is not None and found[0] != output.owner:
        owner, evidence = found
        raise OutputPathError(
            f"{output.describe()} is the output folder of 'geosparse {owner}' (it holds {evidence}); "
            f"'{output.owner}' does not write into another command's folder: give another folder"
        )


def _write_owner(folder: Path, owner: str) -> None:
    tmp = folder / f".{OWNER_FILE}.{secrets.token_hex(6)}"
    tmp.write_text(json.dumps({"owner": owner}) + "\n")
    os.replace(tmp, folder / OWNER_FILE)


def _check_writable(output: Output) -> None:
    place = output.path if output.kind == FOLDER else output.path.parent
    existing = next(p for p in (place, *place.parents) if os.path.lexists(p))
    if not existing.is_dir():
        raise OutputPathError(f"cannot write {output.describe()}: {existing} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".geosparse-probe.", dir=existing)
    except OSError as exc:
        raise OutputPathError(
            f"cannot write {output.describe()}: the folder {existing} does not accept new files "
            f"({exc.strerror}); choose a writable folder"
        ) from None
    os.close(fd)
    os.unlink(probe)


def _absolute(path) -> Path:
    return Path(os.path.abspath(path))


def _resolved(path: Path) -> Path:
    return _absolute(path).resolve()


def _same(a: Path, b: Path) -> bool:
    if _resolved(a) == _resolved(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist
        return False


def _rename_all(temps: dict[Output, Path]) -> None:
    """Rename every temporary file onto its target; undo them all if one fails."""
    done: list[tuple[Path, bool, Path | None]] = []  # target, existed before, its backup
    try:
        for output, tmp in temps.items():
            os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the file the usual mode
            existed = os.path.lexists(output.path)
            backup = _backup(output.path) if existed else None
            os.replace(tmp, output.path)
            done.append((output.path, existed, backup))
    except BaseException:
        for target, existed, backup in reversed(done):
            if backup is not None:
                os.replace(backup, target)
            elif not existed:
                target.unlink()
        raise
    finally:
        for _, _, backup in done:
            if backup is not None:
                with contextlib.suppress(FileNotFoundError):
                    backup.unlink()


def _backup(path: Path) -> Path | None:
    """A hard link to the file ``path``, to bring it back if a later rename fails.

    None where the file system has no hard links: then that file cannot come back.
    """
    backup = path.with_name(f".{path.name}.{secrets.token_hex(6)}.backup")
    try:
        os.link(path, backup, follow_symlinks=False)
    except OSError:
        return None
    return backup


@contextlib.contextmanager
def exclusive(out: Path, activity: str = "evaluation") -> Iterator[None]:
    """Hold the fcntl lock of ``out/.lock`` while the block runs, then remove the file: a
    second run into ``out`` is refused ("another ``activity`` is writing to ...").

    The kernel drops an fcntl lock when its process ends, however it ends, so a ``.lock`` left
    by a killed run locks nothing and is reused. The file is removed while still locked; a run
    that opened it just before then finds, once it holds the lock, that the path names another
    file (or none) and starts over, so two runs never hold locks on different files.
    """
    path = Path(out) / LOCK_FILE
    while True:
        fh = open(path, "a")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            raise ConfigError(
                f"another {activity} is writing to {out}; wait for it or use another --out"
            ) from None
        if _names_file(path, fh):
            break
        fh.close()
    try:
        yield
    finally:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
        fh.close()


def _names_file(path: Path, fh) -> bool:
    try:
        named = os.stat(path)
    except FileNotFoundError:
        return False
    held = os.fstat(fh.fileno())
    return (named.st_dev, named.st_ino) == (held.st_dev, held.st_ino)
