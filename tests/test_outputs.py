"""The output writer: every output checked before any work, all written together or none."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from geosparse import outputs as outputs_module
from geosparse.errors import OutputPathError
from geosparse.outputs import OutputSet


def tree(root: Path) -> dict[str, bytes | str | None]:
    """Every path under ``root`` (hidden ones too): a file's bytes, a link's target, None for a folder."""
    return {
        str(p.relative_to(root)): os.readlink(p) if p.is_symlink() else None if p.is_dir() else p.read_bytes()
        for p in sorted(root.rglob("*"))
    }


def can_create_in(folder: Path) -> bool:
    try:
        (folder / ".probe").write_bytes(b"")
    except OSError:
        return False
    (folder / ".probe").unlink()
    return True


@pytest.fixture
def unwritable(tmp_path):
    """A folder that refuses new files: a read-only one, or where permissions do not bind
    (running as root) a kernel file system that takes no files."""
    folder = tmp_path / "read-only"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        if not can_create_in(folder):
            yield folder
            return
        for candidate in (Path("/sys"), Path("/proc")):
            if candidate.is_dir() and not can_create_in(candidate):
                yield candidate
                return
        pytest.skip("no folder here refuses new files (root, and no read-only file system)")
    finally:
        folder.chmod(0o755)


def test_outputs_are_written_together(tmp_path):
    outputs = OutputSet()
    a = outputs.file(tmp_path / "a.txt", "--a")
    b = outputs.file(tmp_path / "sub" / "b.txt", "--b")
    outputs.check()
    assert tree(tmp_path) == {}, "checking writes nothing"
    with outputs.commit() as staged:
        staged[a].write_text("A")
        staged[b].write_text("B")
        assert not (tmp_path / "a.txt").exists(), "nothing is in place before the block ends"
    assert tree(tmp_path) == {"a.txt": b"A", "sub": None, "sub/b.txt": b"B"}
    assert oct((tmp_path / "a.txt").stat().st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_an_error_while_writing_leaves_nothing(tmp_path):
    (tmp_path / "old.txt").write_text("old")
    before = tree(tmp_path)
    outputs = OutputSet()
    old = outputs.file(tmp_path / "old.txt", "--old")
    new = outputs.file(tmp_path / "new" / "deeper" / "new.txt", "--new")
    outputs.check()
    with pytest.raises(RuntimeError), outputs.commit() as staged:
        staged[old].write_text("replaced")
        staged[new].write_text("new")
        raise RuntimeError("the second writer fails")
    assert tree(tmp_path) == before, "no temporary file, no created folder, the old file intact"


def test_interrupt_while_writing_leaves_nothing(tmp_path):
    outputs = OutputSet()
    out = outputs.file(tmp_path / "x.npy", "--out")
    outputs.check()
    with pytest.raises(KeyboardInterrupt), outputs.commit() as staged:
        staged[out].write_bytes(b"half")
        raise KeyboardInterrupt
    assert tree(tmp_path) == {}


def test_a_failed_rename_undoes_the_ones_before(tmp_path, monkeypatch):
    (tmp_path / "first.txt").write_text("first, old")
    outputs = OutputSet()
    first = outputs.file(tmp_path / "first.txt", "--first")
    second = outputs.file(tmp_path / "second.txt", "--second")
    third = outputs.file(tmp_path / "third.txt", "--third")
    outputs.check()
    real_replace, calls = os.replace, []

    def replace(src, dst):
        calls.append(Path(dst).name)
        if Path(dst).name == "third.txt":
            raise OSError(28, "No space left on device", str(dst))
        return real_replace(src, dst)

    monkeypatch.setattr(outputs_module.os, "replace", replace)
    with (
        pytest.raises(OutputPathError, match="cannot write --third .*No space left"),
        outputs.commit() as staged,
    ):
        for output, text in ((first, "first, new"), (second, "second"), (third, "third")):
            staged[output].write_text(text)
    assert calls[:3] == ["first.txt", "second.txt", "third.txt"]
    assert tree(tmp_path) == {"first.txt": b"first, old"}, "the overwritten file is back, the new one gone"


def test_an_output_that_is_never_staged_is_not_written(tmp_path):
    outputs = OutputSet()
    outputs.file(tmp_path / "unused.png", "--preview")
    used = outputs.file(tmp_path / "used.txt", "--out")
    outputs.check()
    with outputs.commit() as staged:
        staged[used].write_text("x")
    assert tree(tmp_path) == {"used.txt": b"x"}


def test_output_equal_to_an_input_is_refused(tmp_path):
    (tmp_path / "in.png").write_bytes(b"input")
    (tmp_path / "link.png").symlink_to(tmp_path / "in.png")
    os.link(tmp_path / "in.png", tmp_path / "hard.png")
    (tmp_path / "sub").mkdir()
    for spelling in ("in.png", "link.png", "hard.png", "sub/../in.png"):
        outputs = OutputSet()
        outputs.input(tmp_path / "in.png", "--depth")
        outputs.file(tmp_path / spelling, "--out")
        with pytest.raises(OutputPathError, match="is the input --depth"):
            outputs.check()
    outputs = OutputSet()  # and the other way round: the input named through the link
    outputs.input(tmp_path / "link.png", "--depth")
    outputs.file(tmp_path / "in.png", "--out")
    with pytest.raises(OutputPathError, match="is the input --depth"):
        outputs.check()


def test_two_outputs_on_one_path_are_refused(tmp_path):
    (tmp_path / "real.png").write_bytes(b"")
    (tmp_path / "alias.png").symlink_to(tmp_path / "real.png")
    for second in ("s.png", "./s.png"):
        outputs = OutputSet()
        outputs.file(tmp_path / "s.png", "--out")
        outputs.file(tmp_path / second, "--preview")
        with pytest.raises(OutputPathError, match="--out and --preview are both"):
            outputs.check()
    outputs = OutputSet()
    outputs.file(tmp_path / "real.png", "--out")
    outputs.file(tmp_path / "alias.png", "--preview")
    with pytest.raises(OutputPathError, match="--out and --preview are both"):
        outputs.check()


def test_kinds_and_suffixes(tmp_path):
    (tmp_path / "d.npy").mkdir()
    (tmp_path / "file").write_text("")
    cases = [
        (lambda o: o.file(tmp_path / "d.npy", "--out", (".npy",)), "is a folder; give a file name"),
        (lambda o: o.folder(tmp_path / "file", "--out"), "is a file, not a folder"),
        (lambda o: o.file(tmp_path / "file" / "x.npy", "--out"), "is a file, not a folder"),
        (lambda o: o.folder(tmp_path / "file" / "run", "--out"), "is a file, not a folder"),
        (lambda o: o.file(tmp_path / "x.jpg", "--out", (".npy", ".png")), "must end with .npy or .png"),
        (lambda o: o.file(Path(os.devnull), "--out"), "not a regular file"),
    ]
    for register, message in cases:
        outputs = OutputSet()
        register(outputs)
        with pytest.raises(OutputPathError, match=message):
            outputs.check()
    outputs = OutputSet()
    outputs.file(tmp_path / "UPPER.NPY", "--out", (".npy",))
    outputs.folder(tmp_path / "existing-or-not", "--run")
    outputs.check()


def test_unwritable_folder_is_refused_before_any_work(unwritable):
    for register in (
        lambda o: o.file(unwritable / "s.npy", "--out"),
        lambda o: o.folder(unwritable / "run", "--out"),
    ):
        outputs = OutputSet()
        register(outputs)
        with pytest.raises(OutputPathError, match="does not accept new files"):
            outputs.check()


def test_folder_output_is_removed_again_only_while_empty(tmp_path):
    outputs = OutputSet()
    run = outputs.folder(tmp_path / "runs" / "a", "--out")
    outputs.check()
    with pytest.raises(RuntimeError), outputs.commit() as staged:
        assert staged[run].is_dir()
        raise RuntimeError
    assert tree(tmp_path) == {}, "the folders it created are gone"
    with pytest.raises(RuntimeError), outputs.commit() as staged:
        (staged[run] / "results.jsonl").write_text("{}\n")
        raise RuntimeError
    assert (tmp_path / "runs" / "a" / "results.jsonl").is_file(), "finished results stay"


def test_io_errors_while_writing_name_the_output(tmp_path):
    outputs = OutputSet()
    out = outputs.file(tmp_path / "s.npy", "--out")
    outputs.check()
    with pytest.raises(OutputPathError, match=r"cannot write --out .*s\.npy: Disk quota exceeded"):
        with outputs.commit() as staged:
            raise OSError(122, "Disk quota exceeded", str(staged[out]))
    assert tree(tmp_path) == {}
    with pytest.raises(OSError, match="elsewhere") as info, outputs.commit():
        raise OSError(5, "elsewhere", "/some/input/file")
    assert not isinstance(info.value, OutputPathError), "an error about another file is not relabelled"


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=st.text(min_size=1, max_size=300), suffix=st.sampled_from(["", ".npy", ".png"]))
def test_any_name_is_written_or_refused_cleanly(tmp_path, name, suffix):
    outputs = OutputSet()
    out = outputs.file(tmp_path / "fuzz" / (name + suffix), "--out")
    try:
        outputs.check()
        with outputs.commit() as staged:
            staged[out].write_bytes(b"x")
    except OutputPathError:
        return
    assert out.path.read_bytes() == b"x"
    out.path.unlink()


def test_an_output_that_is_a_symlink_is_replaced_not_written_through(tmp_path):
    (tmp_path / "elsewhere.txt").write_text("someone else's")
    (tmp_path / "out.txt").symlink_to(tmp_path / "elsewhere.txt")
    outputs = OutputSet()
    out = outputs.file(tmp_path / "out.txt", "--out")
    outputs.check()
    with outputs.commit() as staged:
        staged[out].write_text("new")
    assert not (tmp_path / "out.txt").is_symlink() and (tmp_path / "out.txt").read_text() == "new"
    assert (tmp_path / "elsewhere.txt").read_text() == "someone else's"


def test_io_errors_inside_a_folder_output_name_that_folder(tmp_path):
    # an error about a file inside a folder output (not a staged file) is that folder's; one
    # beside a file output is that file's
    outputs = OutputSet()
    single = outputs.file(tmp_path / "one" / "s.npy", "--out")
    folder = outputs.folder(tmp_path / "runs", "--out-dir")
    assert outputs.outputs == (single, folder)
    outputs.check()
    with pytest.raises(OutputPathError, match=r"cannot write --out-dir .*runs: No space left.*kept\)$"):
        with outputs.commit() as staged:
            staged[folder]
            raise OSError(28, "No space left", str(tmp_path / "runs" / "figures" / "a.png"))
    with pytest.raises(OutputPathError, match=r"cannot write --out .*s\.npy: No space left on device$"):
        with outputs.commit() as staged:
            staged[single]
            raise OSError(28, "No space left on device", str(tmp_path / "one" / ".cache"))
    # a file next to the folder output is not in it
    with pytest.raises(OSError) as info, outputs.commit():
        raise OSError(28, "No space left", str(tmp_path / "runs-other" / "x"))
    assert not isinstance(info.value, OutputPathError)


def test_a_failed_rename_brings_back_an_output_that_was_a_symlink(tmp_path, monkeypatch):
    # the backup of a target that is a symlink is a link to the symlink itself, not to its target
    (tmp_path / "elsewhere.txt").write_text("someone else's")
    (tmp_path / "a.txt").symlink_to(tmp_path / "elsewhere.txt")
    outputs = OutputSet()
    first = outputs.file(tmp_path / "a.txt", "--out")
    second = outputs.file(tmp_path / "b.txt", "--other")
    outputs.check()
    real = os.replace

    def failing(src, dst, *args, **kwargs):
        if Path(dst).name == "b.txt":
            raise OSError(28, "No space left", str(dst))
        return real(src, dst, *args, **kwargs)

    monkeypatch.setattr(outputs_module.os, "replace", failing)
    with pytest.raises(OutputPathError), outputs.commit() as staged:
        staged[first].write_text("new a")
        staged[second].write_text("new b")
    monkeypatch.undo()
    assert (tmp_path / "a.txt").is_symlink() and os.readlink(tmp_path / "a.txt") == str(
        tmp_path / "elsewhere.txt"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "elsewhere.txt"]
