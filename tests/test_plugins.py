"""Samplers, backends, datasets, protocols and executors from outside geosparse: the one registry,
``py:`` specs, installed entry points (the example plugin of examples/plugin, "installed" with its
dist-info on the path), option checks, and hostile plugins through the library and the CLI."""

from __future__ import annotations

import importlib
import json
import re
from pathlib import Path

import numpy as np
import pytest

from geosparse import Intrinsics
from geosparse.cli import main
from geosparse.completion import BACKENDS, check_backend_spec, complete, get_backend
from geosparse.datasets import DATASETS, check_dataset_options, open_dataset
from geosparse.datasets.protocols import PROTOCOLS
from geosparse.errors import (
    BackendError,
    BackendOutputError,
    ConfigError,
    PluginError,
    UnknownNameError,
)
from geosparse.evaluation.config import canonical_spec
from geosparse.executors import EXECUTORS, LocalExecutor
from geosparse.options import format_spec, parse_spec
from geosparse.registry import Registry
from geosparse.samplers import SAMPLERS, sample

from .plugin_env import install_example

HOSTILE = Path(__file__).resolve().parent / "hostile_plugins.py"
BROKEN = Path(__file__).resolve().parent / "broken_plugin.py"
REGISTRIES = (BACKENDS, SAMPLERS, DATASETS, PROTOCOLS, EXECUTORS)
IDW = "py:geosparse_example.backend:InverseDistance"
NPZ = "py:geosparse_example.dataset:open_npz_folder"


def _refresh():
    importlib.invalidate_caches()
    for registry in REGISTRIES:
        registry.refresh()


@pytest.fixture
def example_plugin(tmp_path_factory, monkeypatch):
    """The example plugin importable and its entry points visible, as if pip-installed."""
    paths = install_example(tmp_path_factory.mktemp("site"))
    for path in paths:
        monkeypatch.syspath_prepend(str(path))
    _refresh()
    yield paths
    _refresh()  # read again, lazily, once monkeypatch has taken the paths away


def _dist_info(site: Path, name: str, groups: dict) -> None:
    info = site / f"{name.replace('-', '_')}-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    text = "".join(
        f"[{group}]\n" + "".join(f"{k} = {v}\n" for k, v in points.items()) + "\n"
        for group, points in groups.items()
    )
    (info / "entry_points.txt").write_text(text)


def _plane(h=24, w=32, seed=0):
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:h, 0:w]
    depth = (1.5 + 0.02 * rows + 0.01 * cols).astype(np.float32)
    rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    return rgb, depth


def _sparse(depth, n=12, seed=1):
    rng = np.random.default_rng(seed)
    flat = rng.choice(depth.size, n, replace=False)
    sparse = np.zeros_like(depth)
    sparse.flat[flat] = depth.flat[flat]
    return sparse


def _npz_folder(root: Path, n=2) -> Path:
    root.mkdir(parents=True)
    for i in range(n):
        rgb, depth = _plane(seed=i)
        np.savez(root / f"f{i}.npz", rgb=rgb, depth=depth + 0.3 * i, intrinsics=[30.0, 30.0, 16.0, 12.0])
    return root


# ----------------------------------------------------------------------------- specs and registry
def test_py_specs_keep_their_colons_and_take_options_after_a_comma():
    assert parse_spec("py:pkg.mod:make,scale=2, mode=fast") == (
        "py:pkg.mod:make",
        {"scale": 2, "mode": "fast"},
    )
    assert parse_spec("py:dir/file.py:make") == ("py:dir/file.py:make", {})
    assert format_spec("py:pkg.mod:make", {"b": 1, "a": True}) == "py:pkg.mod:make,a=True,b=1"
    assert canonical_spec("py:pkg.mod:make, b=1,a=2") == "py:pkg.mod:make,a=2,b=1"
    assert canonical_spec("geometry: window=7, beta=4") == "geometry:beta=4,window=7"


def test_a_registry_checks_options_by_signature_and_lists_names():
    things = Registry("thing", title="test thing", meta={"colour": "red"})

    @things.register("a", colour="blue")
    def make_a(size: int = 3, mode: str = "x"):
        return ("a", size, mode)

    things.register("b", lambda: "b")
    assert things.names() == ["a", "b"] and "a" in things and "c" not in things
    assert things.build("a:size=5") == ("a", 5, "x")
    assert things.build("a", mode="y") == ("a", 3, "y")
    assert things.member("a").meta == {"colour": "blue"} and things.member("b").meta == {"colour": "red"}
    assert not things.member("a").external
    with pytest.raises(ConfigError, match="^unknown option sise for thing 'a'; options are size, mode$"):
        things.check("a:sise=1")
    with pytest.raises(ConfigError, match="^option size of thing 'a' must be an integer, got 1.5$"):
        things.check("a:size=1.5")
    with pytest.raises(
        UnknownNameError, match="^unknown test thing 'c'; choose one of a, b, or name your own"
    ):
        things.check("c")
    with pytest.raises(UnknownNameError, match="^test thing names are strings, got None; choose one of a, b"):
        things.member(None)
    with pytest.raises(TypeError, match="registrations take no"):
        things.register("d", colour2="x")(make_a)


def test_lazy_members_import_only_when_used(tmp_path, monkeypatch):
    (tmp_path / "geosparse_lazy_probe.py").write_text("def make(n: int = 1):\n    return n * 2\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    things = Registry("thing")
    things.register_lazy("lazy", "geosparse_lazy_probe:make")
    assert things.names() == ["lazy"]
    import sys

    assert "geosparse_lazy_probe" not in sys.modules
    assert things.build("lazy:n=4") == 8
    assert not things.member("lazy").external
    # resolved on every use, not kept: a module imported afresh (Ray's absence simulated by the
    # executor tests) is what the next use sees
    del sys.modules["geosparse_lazy_probe"]
    # another size than before, so that no stale bytecode of it can be used
    (tmp_path / "geosparse_lazy_probe.py").write_text("def make(n: int = 1):\n    return n * 30\n")
    importlib.invalidate_caches()
    assert things.build("lazy:n=4") == 120


def test_every_kind_is_one_registry_and_ray_is_not_loaded_to_list_executors():
    assert [r.kind for r in REGISTRIES] == ["backend", "sampler", "dataset", "protocol", "executor"]
    assert [r.group for r in REGISTRIES] == [
        "geosparse.backends",
        "geosparse.samplers",
        "geosparse.datasets",
        "geosparse.protocols",
        "geosparse.executors",
    ]
    assert {"local", "ray"} <= set(EXECUTORS.names())
    assert isinstance(EXECUTORS.build("local"), LocalExecutor)
    assert EXECUTORS.build("local:workers=2").workers == 2
    with pytest.raises(ConfigError, match="unknown option gpus for executor 'local'"):
        EXECUTORS.check("local:gpus=2")
    assert PROTOCOLS.names() == ["full", "marigold-dc-nyu"]


def test_entry_points_are_read_once_and_nothing_is_imported_to_list_them(tmp_path, monkeypatch):
    import geosparse.registry as registry_module

    site = tmp_path / "site"
    _dist_info(site, "geosparse-broken", {"geosparse.backends": {"broken": "geosparse_missing_module:make"}})
    monkeypatch.syspath_prepend(str(site))
    calls = []
    real = registry_module.entry_points
    monkeypatch.setattr(registry_module, "entry_points", lambda group: calls.append(group) or real(group))
    backends = Registry("backend", title="completion backend", group="geosparse.backends")
    backends.register("nearest", lambda: None)
    assert backends.names() == ["broken", "nearest"]  # listed, not imported: nothing raises
    assert "broken" in backends and backends.describe().startswith("broken, nearest, or py:")
    backends.check("nearest")
    assert calls == ["geosparse.backends"]
    with pytest.raises(PluginError) as caught:
        backends.check("broken")
    message = str(caught.value)
    assert message.startswith(
        "backend 'broken' (entry point 'broken = geosparse_missing_module:make' of geosparse-broken 0.1) "
        "cannot be loaded: ModuleNotFoundError: No module named 'geosparse_missing_module'"
    )
    assert message.endswith("; reinstall or uninstall geosparse-broken")
    assert calls == ["geosparse.backends"]


# ----------------------------------------------------------------------------- the example plugin
def _idw_reference(sparse, neighbours, power):
    """Inverse-distance weighting pixel by pixel, with every distance computed; and the (H, W)
    bool pixels whose nearest ``neighbours`` are unambiguous (no tie at the last one)."""
    rows, cols = np.nonzero(sparse)
    values = sparse[rows, cols].astype(np.float64)
    dense, clear = np.zeros(sparse.shape), np.ones(sparse.shape, dtype=bool)
    for r in range(sparse.shape[0]):
        for c in range(sparse.shape[1]):
            d = np.hypot(rows - r, cols - c)
            order = np.argsort(d, kind="stable")
            nearest = order[:neighbours]
            clear[r, c] = len(order) == neighbours or d[order[neighbours]] > d[nearest[-1]] + 1e-9
            if d[nearest[0]] == 0:
                dense[r, c] = values[nearest[0]]
                continue
            w = 1 / d[nearest] ** power
            dense[r, c] = (w * values[nearest]).sum() / w.sum()
    return dense, clear


def _assert_idw(dense, sparse, neighbours, power):
    reference, clear = _idw_reference(sparse, neighbours, power)
    assert clear.mean() > 0.9
    np.testing.assert_allclose(dense[clear], reference[clear], rtol=1e-6)


def test_the_example_backend_by_entry_point_and_by_py_spec(example_plugin):
    rgb, depth = _plane()
    sparse = _sparse(depth)
    assert "idw" in BACKENDS.names() and "npz-folder" in DATASETS.names()
    by_name = complete(rgb, sparse, backend="idw:neighbours=3,power=1.5")
    by_path = complete(rgb, sparse, backend=f"{IDW},neighbours=3,power=1.5")
    np.testing.assert_array_equal(by_name, by_path)
    assert by_name.dtype == np.float32 and by_name.shape == depth.shape
    _assert_idw(by_name, sparse, 3, 1.5)
    assert BACKENDS.member("idw").origin.startswith("entry point 'idw = geosparse_example.backend:")
    assert BACKENDS.member(IDW).origin == IDW


@pytest.mark.parametrize(
    "spec, message",
    [
        ("idw:power=0", "option power of backend 'idw' must be a finite number > 0, got 0"),
        ("idw:colour=red", "unknown option colour for backend 'idw'; options are neighbours, power"),
        (f"{IDW},neighbours=0", f"option neighbours of backend '{IDW}' must be a positive integer, got 0"),
        ("py:geosparse_no_such_pkg.mod:make", "no module named 'geosparse_no_such_pkg' in this Python;"),
        ("py:geosparse_example.backend:Nope", "geosparse_example.backend has no 'Nope'; check the name"),
        ("py:geosparse_example.backend", "must look like py:package.module:factory or py:path/to/file.py"),
        (
            f"py:{BROKEN}:make",
            "broken_plugin.py failed: ModuleNotFoundError: No module named 'geosparse_test_",
        ),
        ("py:no/such/file.py:make", "there is no file no/such/file.py"),
    ],
)
def test_plugin_options_and_loading_are_checked_like_built_ins(example_plugin, spec, message):
    with pytest.raises(ConfigError) as caught:
        check_backend_spec(spec)
    assert message in str(caught.value)
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize(
    "name, error, message",
    [
        ("Raising", PluginError, "(py:{path}:Raising) raised RuntimeError: no GPU here"),
        ("NoComplete", PluginError, "built a object, which has no complete(rgb, sparse, intrinsics) method"),
        (
            "WrongShape",
            BackendOutputError,
            "returned dense depth of shape (23, 32) for input of shape (24, 32)",
        ),
        ("WrongDtype", BackendOutputError, "returned dense depth of dtype float64; return float32 metres"),
        ("NaNs", BackendOutputError, "returned dense depth with 1 NaN/inf pixels of 768"),
        (
            "Millimetres",
            BackendOutputError,
            "returned depth 1e+03 times the sparse depth at the sparse points",
        ),
        ("Crashing", BackendError, "backend 'crashing' raised RuntimeError: CUDA error: device-side assert"),
    ],
)
def test_hostile_backends_give_one_clear_error(name, error, message):
    rgb, depth = _plane()
    with pytest.raises(error) as caught:
        complete(rgb, _sparse(depth), backend=f"py:{HOSTILE}:{name}")
    assert message.format(path=HOSTILE) in str(caught.value)


def test_a_file_plugin_loads_once_and_writes_no_bytecode_beside_it(tmp_path, monkeypatch):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "net.py").write_text(HOSTILE.read_text())
    monkeypatch.chdir(tmp_path)
    first = get_backend("py:mine/net.py:Slow,delay=0.5")
    second = get_backend(f"py:{folder / 'net.py'}:Slow")
    assert type(first) is type(second) and first.delay == 0.5 and second.delay == 30.0
    assert sorted(p.name for p in folder.iterdir()) == ["net.py"]


def test_a_plugin_sampler_and_protocol_work_as_built_ins(tmp_path):
    code = (
        "import numpy as np\n"
        "def corners(request, rng, margin: int = 0):\n"
        "    h, w = request.depth.shape\n"
        "    m = margin\n"
        "    return np.array([m * w + m, m * w + w - 1 - m, (h - 1 - m) * w + m]), None\n"
        "def flipped(frame, axis: int = 1):\n"
        "    import dataclasses\n"
        "    return dataclasses.replace(frame, depth=np.flip(frame.depth, axis).copy())\n"
    )
    (tmp_path / "mine.py").write_text(code)
    _, depth = _plane()
    drawn = sample(depth, 3, sampler=f"py:{tmp_path / 'mine.py'}:corners,margin=1", seed=0)
    assert drawn.rows.tolist() == [1, 1, 22] and drawn.cols.tolist() == [1, 30, 1]
    assert drawn.values.tolist() == depth[[1, 1, 22], [1, 30, 1]].tolist()
    with pytest.raises(ConfigError, match="unknown option edge for sampler 'py:"):
        sample(depth, 3, sampler=f"py:{tmp_path / 'mine.py'}:corners,edge=1")
    with pytest.raises(ConfigError, match="returned 3 indices of shape \\(3,\\) for k=2"):
        sample(depth, 2, sampler=f"py:{tmp_path / 'mine.py'}:corners")
    from geosparse.datasets.protocols import apply_protocol

    frame = open_dataset("synthetic", frames=1, width=32, height=24)[0]
    flipped = apply_protocol(frame, f"py:{tmp_path / 'mine.py'}:flipped,axis=0")
    np.testing.assert_array_equal(flipped.depth, frame.depth[::-1])


def test_dataset_options_are_checked_by_signature(example_plugin, tmp_path):
    folder = _npz_folder(tmp_path / "frames")
    assert check_dataset_options("npz-folder", {"path": str(folder), "max_depth": 5}) == {
        "path": str(folder),
        "max_depth": 5.0,
    }
    with pytest.raises(
        ConfigError, match="^unknown option scale for dataset 'npz-folder'; options are path, max"
    ):
        check_dataset_options("npz-folder", {"path": str(folder), "scale": 2})
    with pytest.raises(ConfigError, match=f"^option max_depth of dataset '{NPZ}' must be a finite number"):
        check_dataset_options(NPZ, {"max_depth": "far"})
    frames = open_dataset(NPZ, path=str(folder))
    assert frames.ids == ["f0", "f1"] and frames[1].depth.dtype == np.float32
    np.testing.assert_allclose(frames[1].depth, _plane(seed=1)[1] + 0.3, rtol=1e-6)
    assert frames[0].intrinsics == Intrinsics(30.0, 30.0, 16.0, 12.0)


# ----------------------------------------------------------------------------- the command line
def test_cli_complete_with_the_plugin_by_both_names(example_plugin, tmp_path, capsys):
    from PIL import Image

    rgb, depth = _plane()
    sparse = _sparse(depth)
    Image.fromarray(rgb).save(tmp_path / "rgb.png")
    np.save(tmp_path / "sparse.npy", sparse)
    with pytest.raises(SystemExit) as done:
        main(["complete", "--help"])
    assert done.value.code == 0
    listing = "".join(capsys.readouterr().out.split())  # argparse wraps lines, even inside names
    # other test modules register backends of their own when collected: the listing holds at least these
    listed = re.search(r"\(([^()]*),orpy:module:factory;", listing)
    assert listed is not None, listing
    names = listed.group(1).split(",")
    assert names == sorted(names)
    assert {"colorization", "idw", "learned", "linear", "marigold-dc", "nearest", "torch-module"} <= set(
        names
    )
    for i, spec in enumerate(["idw:power=1", f"{IDW},power=1"]):
        args = ["complete", "--rgb", tmp_path / "rgb.png", "--sparse", tmp_path / "sparse.npy"]
        assert main([*map(str, args), "--backend", spec, "--out", str(tmp_path / f"d{i}.npy")]) == 0
    np.testing.assert_array_equal(np.load(tmp_path / "d0.npy"), np.load(tmp_path / "d1.npy"))
    _assert_idw(np.load(tmp_path / "d0.npy"), sparse, 4, 1.0)


@pytest.mark.parametrize(
    "name, message",
    [
        ("Raising", "raised RuntimeError: no GPU here"),
        ("WrongShape", "returned dense depth of shape (23, 32) for input of shape (24, 32)"),
        ("NaNs", "returned dense depth with 1 NaN/inf pixels"),
        ("Nope", "hostile_plugins.py has no 'Nope'"),
    ],
)
def test_cli_complete_with_a_hostile_plugin_is_one_error_line(tmp_path, capsys, name, message):
    from PIL import Image

    rgb, depth = _plane()
    Image.fromarray(rgb).save(tmp_path / "rgb.png")
    np.save(tmp_path / "sparse.npy", _sparse(depth))
    before = sorted(tmp_path.iterdir())
    args = ["complete", "--rgb", tmp_path / "rgb.png", "--sparse", tmp_path / "sparse.npy"]
    code = main([*map(str, args), "--backend", f"py:{HOSTILE}:{name}", "--out", str(tmp_path / "d.npy")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("error: ") and message in err[0]
    assert sorted(tmp_path.iterdir()) == before


def _records(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]


EVALUATE = ["--k", "10,20", "--samplers", "uniform,geometry", "--seeds", "0,1", "--no-plots", "--no-progress"]


def test_cli_evaluate_with_the_plugin_dataset_and_backend_by_both_names(example_plugin, tmp_path, capsys):
    folder = _npz_folder(tmp_path / "frames")
    for dataset, out in (("npz-folder", "a"), (NPZ, "b")):
        args = ["evaluate", "--dataset", dataset, "--path", str(folder), *EVALUATE]
        args += ["--backend", "idw:power=1", "--backend", f"{IDW},power=1", "--backend", "nearest"]
        assert main([*args, "--out", str(tmp_path / out)]) == 0, capsys.readouterr().err
    records = _records(tmp_path / "a")
    assert len(records) == 2 * 2 * 2 * 2 * 3 and {r["status"] for r in records} == {"ok"}
    by_unit = {(r["frame"], r["k"], r["sampler"], r["seed"], r["backend"]): r for r in records}
    for (frame, k, sampler, seed, backend), record in by_unit.items():
        if backend == "idw:power=1":
            twin = by_unit[(frame, k, sampler, seed, f"{IDW},power=1")]
            assert twin["mae"] == record["mae"] and twin["rmse"] == record["rmse"]
    other = {
        (r["frame"], r["k"], r["sampler"], r["seed"], r["backend"]): r["mae"]
        for r in _records(tmp_path / "b")
    }
    assert other == {key: r["mae"] for key, r in by_unit.items()}
    summary = (tmp_path / "a" / "summary.csv").read_text()
    assert f"{IDW},power=1" in summary and "idw:power=1" in summary


def test_cli_evaluate_refuses_bad_dataset_options_before_writing(example_plugin, tmp_path, capsys):
    folder = _npz_folder(tmp_path / "frames")
    for option, message in (
        ("scale=2", "unknown option scale for dataset 'npz-folder'; options are path, max_depth"),
        ("max_depth=far", "option max_depth of dataset 'npz-folder' must be a finite number, got 'far'"),
    ):
        args = ["evaluate", "--dataset", "npz-folder", "--path", str(folder), "--dataset-option", option]
        code = main([*args, *EVALUATE, "--backend", "idw", "--out", str(tmp_path / "run")])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and err == [f"error: {message}"]
        assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("workers", ["1", "2"])  # in this process; in two spawned worker processes
def test_cli_evaluate_keeps_the_other_units_of_a_run_with_hostile_plugins(
    tmp_path, monkeypatch, capsys, workers
):
    work, plugins = tmp_path / "work", tmp_path / "plugins"
    _npz_folder(work / "frames")
    plugins.mkdir()
    (plugins / "hostile.py").write_text(HOSTILE.read_text())
    monkeypatch.chdir(work)
    monkeypatch.syspath_prepend(str(install_example(tmp_path / "site")[0]))
    before = set(tmp_path.rglob("*"))
    hostile = {
        "Raising": "PluginError: backend 'py:../plugins/hostile.py:Raising' "
        "(py:../plugins/hostile.py:Raising) raised RuntimeError: no GPU here",
        "WrongShape": "BackendOutputError: backend 'wrong-shape' returned dense depth of shape (23, 32)",
        "NaNs": "BackendOutputError: backend 'nans' returned dense depth with 1 NaN/inf pixels of 768",
        "Slow,delay=30": "BackendTimeoutError: backend 'py:../plugins/hostile.py:Slow,delay=30' took longer "
        "than 0.5 s on frame 'f",
    }
    args = ["evaluate", "--dataset", NPZ, "--path", "frames", "--k", "10", "--samplers", "uniform"]
    args += ["--seeds", "0", "--no-plots", "--no-progress", "--unit-timeout", "0.5", "--backend", "nearest"]
    args += ["--workers", workers]
    for name in hostile:
        args += ["--backend", f"py:../plugins/hostile.py:{name}"]
    assert main([*args, "--out", "run"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: 8 units failed; see run/summary.md"]
    records = _records(work / "run")
    executor = json.loads((work / "run" / "run.json").read_text())["executor"]
    assert executor["workers"] == int(workers) and executor["processes"] == (workers == "2")
    assert len(records) == 2 * 5
    for record in records:
        if record["backend"] == "nearest":
            assert record["status"] == "ok" and record["mae"] > 0
            continue
        name = record["backend"].rpartition(":")[2]
        assert record["status"] == "failed" and "\n" not in record["error"]
        assert record["error"].startswith(hostile[name]), record["error"]
    new = set(tmp_path.rglob("*")) - before
    assert new and all(p == work / "run" or work / "run" in p.parents for p in new), sorted(new)


# ----------------------------------------------------------------------------- geosparse.evaluate
def test_geosparse_evaluate_returns_the_summary_of_the_cli_run(example_plugin, tmp_path, capsys):
    import geosparse

    folder = _npz_folder(tmp_path / "frames")
    backends = ["idw:power=1", f"{IDW},power=1", "nearest"]
    result = geosparse.evaluate(
        dataset="npz-folder",
        dataset_options={"path": str(folder)},
        samplers=["uniform", "geometry"],
        backends=backends,
        k=[10, 20],
        seeds=[0, 1],
        out=tmp_path / "py",
    )
    args = ["evaluate", "--dataset", NPZ, "--path", str(folder), *EVALUATE]
    for backend in backends:
        args += ["--backend", backend]
    assert main([*args, "--out", str(tmp_path / "cli")]) == 0, capsys.readouterr().err
    assert len(result) == 3 * 2 * 2 and result.failures == [] and result.out == tmp_path / "py"
    assert {(r["backend"], r["k"], r["sampler"]) for r in result} == {
        (b, k, s) for b in backends for k in (10, 20) for s in ("uniform", "geometry")
    }
    cli = {
        (r["frame"], r["k"], r["sampler"], r["seed"], r["backend"]): r["mae"]
        for r in _records(tmp_path / "cli")
    }
    py = {
        (r["frame"], r["k"], r["sampler"], r["seed"], r["backend"]): r["mae"]
        for r in _records(tmp_path / "py")
    }
    assert py == cli
    for row in result:
        maes = [
            mae
            for (_, k, s, _, b), mae in py.items()
            if (b, k, s) == (row["backend"], row["k"], row["sampler"])
        ]
        assert row["n_records"] == 4 and row["mean_mae"] == pytest.approx(np.mean(maes), rel=1e-12)
    frame = result.dataframe
    pandas = pytest.importorskip("pandas")
    assert isinstance(frame, pandas.DataFrame) and len(frame) == 12
    assert frame["mean_mae"].tolist() == [r["mean_mae"] for r in result.rows]


def test_geosparse_evaluate_checks_its_settings_before_running(example_plugin, tmp_path):
    import geosparse

    folder = _npz_folder(tmp_path / "frames")
    with pytest.raises(ConfigError, match="unknown option scale for dataset 'npz-folder'"):
        geosparse.evaluate(
            dataset=f"npz-folder:path={folder},scale=2", backends=["idw"], k=5, seeds=0, out=tmp_path / "r"
        )
    with pytest.raises(ConfigError, match="backends must be spec strings"):
        geosparse.evaluate(dataset="npz-folder", backends=[object()], out=tmp_path / "r")
    with pytest.raises(ConfigError, match="k must be integers"):
        geosparse.evaluate(dataset="npz-folder", k=[1.5], out=tmp_path / "r")
    assert not (tmp_path / "r").exists()
    one = geosparse.evaluate(
        dataset=f"{NPZ},max_depth=9",
        dataset_options={"path": str(folder)},
        samplers="uniform",
        backends="idw",
        k=5,
        seeds=0,
        out=tmp_path / "one",
    )
    assert [(r["backend"], r["k"], r["sampler"], r["n_records"]) for r in one] == [("idw", 5, "uniform", 2)]


def test_metrics_are_public_and_light():
    import subprocess
    import sys

    code = (
        "import sys, geosparse\n"
        "from geosparse.metrics import depth_metrics, coverage\n"
        "import numpy as np\n"
        "gt = np.full((4, 4), 2.0, np.float32); pred = gt + 0.5\n"
        "assert depth_metrics(pred, gt)['mae'] == 0.5 and geosparse.metrics.depth_metrics is depth_metrics\n"
        "print(sorted(m for m in ('geosparse.evaluation', 'torch', 'ray', 'matplotlib') if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_an_unimportable_plugin_stops_a_resumed_run_at_once_and_keeps_its_units(
    example_plugin, tmp_path, capsys
):
    folder = _npz_folder(tmp_path / "frames")
    args = [
        "evaluate",
        "--dataset",
        "npz-folder",
        "--path",
        str(folder),
        "--k",
        "10",
        "--samplers",
        "uniform",
    ]
    args += [
        "--seeds",
        "0",
        "--no-plots",
        "--no-progress",
        "--out",
        str(tmp_path / "run"),
        "--backend",
        "idw",
    ]
    assert main(args) == 0
    kept = {p.name: p.read_bytes() for p in (tmp_path / "run").iterdir() if p.is_file()}
    for spec, message in (
        (f"py:{BROKEN}:make", "broken_plugin.py failed: ModuleNotFoundError: No module named"),
        ("py:geosparse_no_such_pkg.mod:make", "no module named 'geosparse_no_such_pkg' in this Python"),
    ):
        assert main([*args, "--backend", spec]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"error: backend '{spec}': ") and message in err[0]
        assert {p.name: p.read_bytes() for p in (tmp_path / "run").iterdir() if p.is_file()} == kept


def test_an_installed_sampler_and_protocol_appear_by_name(tmp_path, monkeypatch):
    code = (
        "import dataclasses\nimport numpy as np\n"
        "def first(request, rng, step: int = 1):\n"
        "    return np.arange(request.k) * step, None\n"
        "def halved(frame):\n"
        "    return dataclasses.replace(frame, gt=frame.gt / 2)\n"
    )
    (tmp_path / "geosparse_probe_plugin.py").write_text(code)
    _dist_info(
        tmp_path,
        "geosparse-probe",
        {
            "geosparse.samplers": {"first-k": "geosparse_probe_plugin:first"},
            "geosparse.protocols": {"halved": "geosparse_probe_plugin:halved"},
        },
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    _refresh()
    try:
        assert "first-k" in SAMPLERS.names() and "halved" in PROTOCOLS.names()
        _, depth = _plane()
        drawn = sample(depth, 4, sampler="first-k:step=3", seed=0)
        assert drawn.rows.tolist() == [0, 0, 0, 0] and drawn.cols.tolist() == [0, 3, 6, 9]
        with pytest.raises(
            ConfigError, match="^unknown option stride for sampler 'first-k'; options are step$"
        ):
            sample(depth, 4, sampler="first-k:stride=3")
        frame = open_dataset("synthetic", frames=1, width=32, height=24, protocol="gt")[0]
        from geosparse.datasets.protocols import apply_protocol

        np.testing.assert_array_equal(apply_protocol(frame, "halved").gt, frame.gt / 2)
    finally:
        monkeypatch.undo()
        _refresh()


def test_cli_sample_with_a_sampler_of_ones_own(tmp_path, capsys):
    (tmp_path / "mine.py").write_text(
        "import numpy as np\n"
        "def diagonal(request, rng, offset: int = 0):\n"
        "    h, w = request.depth.shape\n"
        "    return np.array([(i + offset) * w + i + offset for i in range(request.k)]), None\n"
    )
    _, depth = _plane()
    np.save(tmp_path / "depth.npy", depth)
    args = ["sample", "--depth", tmp_path / "depth.npy", "--intrinsics", "30,30,16,12", "-k", "5"]
    args += ["--sampler", f"py:{tmp_path / 'mine.py'}:diagonal,offset=2", "--out", tmp_path / "sparse.npy"]
    assert main(list(map(str, args))) == 0, capsys.readouterr().err
    sparse = np.load(tmp_path / "sparse.npy")
    rows, cols = np.nonzero(sparse)
    assert rows.tolist() == cols.tolist() == [2, 3, 4, 5, 6]
    np.testing.assert_array_equal(sparse[rows, cols], depth[rows, cols])
