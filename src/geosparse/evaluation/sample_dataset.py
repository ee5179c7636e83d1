"""Sparse inputs for a whole dataset on disk (``geosparse sample-dataset``), resumable.

For every frame, K and seed, :func:`sample_dataset` draws the sparse input exactly as the
evaluation's unit of that (frame, K, sampler, seed) does (:func:`~geosparse.evaluation.units.
draw_unit_sample`: the generator comes from those parameters alone) and writes it to
``OUT/<frame>/k<K>_seed<S>.npz``:

- ``depth`` (H, W) float32 metres, 0 where nothing was drawn;
- ``rows``, ``cols`` (K,) int64 pixel coordinates in draw order;
- ``weights`` (H, W) float32, the sampler's per-pixel scores (absent for samplers without any);
- ``frame``, ``sampler`` (strings), ``k`` (the K asked for), ``seed``.

The archives are written with fixed time stamps, so the same arrays give the same bytes.
``OUT/samples.jsonl`` logs each finished unit (file, size, SHA-256, or the failure); a unit
whose file is there, logged with the same size, is skipped when the command runs again. The
settings of ``OUT/config.json`` are compared with a rerun's as resolved settings
(:mod:`~geosparse.evaluation.resume`), and a log line that is not an entry is refused with its
line number. ``OUT/manifest.json`` (the settings, the frames, every file in frame, K, seed
order, the failures) is rebuilt from the log at the end, so it does not depend on the executor,
on the order the frames finished in, or on interruptions; ``OUT/run.json`` records the command
and where it ran.

Outputs go through :class:`~geosparse.outputs.OutputSet` as in the evaluation: the folder is
checked before any work (not a file, not an input, writable), a run that fails before its first
file removes the folder it created, every archive is moved into place whole or not at all, and
manifest.json and run.json are written together. The driver is the only writer, whatever the
executor.
"""

from __future__ import annotations

import hashlib
import io
import json
import re
import sys
import time
import traceback
import zipfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..errors import ConfigError, WorkerLostError
from ..executors import FrameTask
from ..io import atomic_write
from ..limits import check_counts, check_seed_value
from ..outputs import OutputSet
from ..samplers import SparseSample, check_sampler_spec, resolved_sampler_spec
from .config import canonical_spec, check_grid
from .records import sample_entry_problem
from .resume import changed_settings, read_settings
from .runner import ResultsStore, open_configured_dataset, run_folder, select_frames
from .units import draw_unit_sample, prepare_frame

__all__ = [
    "write_unit",
    "SampleDatasetConfig",
    "SampleDatasetJob",
    "sample_dataset",
    "npz_bytes",
    "LOG_FILE",
    "MANIFEST_FILE",
]

LOG_FILE = "samples.jsonl"
MANIFEST_FILE = "manifest.json"
SETTINGS_FILE = "config.json"
RUN_FILE = "run.json"
#: Settings that change what a file means; a resumed run must keep them.
FIXED_SETTINGS = ("dataset", "dataset_options", "sample_from", "sampler")
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)
#: Names in the output folder that are not frame folders.
_OWN_FILES = frozenset({LOG_FILE, MANIFEST_FILE, SETTINGS_FILE, RUN_FILE})


@dataclass
class SampleDatasetConfig:
    """What to sample: one sampler spec, every K and seed, over a dataset's frames.

    ``dataset``, ``dataset_options``, ``frames``, ``limit`` and ``sample_from`` mean what they
    mean in :class:`~geosparse.evaluation.EvaluationConfig`.
    """

    dataset: str
    sampler: str
    ks: Sequence[int]
    seeds: Sequence[int] = (0,)
    dataset_options: dict = field(default_factory=dict)
    frames: Sequence[str] | None = None
    limit: int | None = None
    sample_from: str = "depth"
    command: Sequence[str] | None = None
    progress: bool = True

    def __post_init__(self) -> None:
        self.sampler = canonical_spec(self.sampler)
        self.ks = check_counts(self.ks, "every K")
        self.seeds = tuple(check_seed_value(s, "every seed") for s in self.seeds)
        self.frames = None if self.frames is None else tuple(str(f) for f in self.frames)
        check_grid({"ks": self.ks, "seeds": self.seeds}, self.sample_from, self.limit)

    def fixed_settings(self) -> dict:
        return json.loads(json.dumps({name: getattr(self, name) for name in FIXED_SETTINGS}, default=str))

    def units(self, frame_id: str) -> list[tuple[str, int, int]]:
        return [(frame_id, k, seed) for k in self.ks for seed in self.seeds]


# ----------------------------------------------------------------------------- files
def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An ``.npz`` archive (deflated) of ``arrays``, byte-identical for identical arrays."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, array in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asarray(array), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            archive.writestr(info, member.getvalue())
    return buffer.getvalue()


def _sample_arrays(drawn: SparseSample, frame_id: str, k: int, seed: int, sampler: str) -> dict:
    arrays = {"depth": drawn.depth.astype(np.float32), "rows": drawn.rows, "cols": drawn.cols}
    if drawn.weights is not None:
        arrays["weights"] = drawn.weights.astype(np.float32)
    arrays.update(frame=np.array(frame_id), sampler=np.array(sampler), k=np.int64(k), seed=np.int64(seed))
    return arrays


def _safe(name: str) -> str:
    """A file-system name for a frame id (no separators; no leading dot, so never ``..``)."""
    return re.sub(r"^\.", "_", re.sub(r"[^A-Za-z0-9_.=-]+", "_", name))


def unit_file(frame_id: str, k: int, seed: int) -> str:
    """The path of a unit's archive, relative to the output folder."""
    return f"{_safe(frame_id)}/k{k}_seed{seed}.npz"


# ----------------------------------------------------------------------------- the job
def _entry(unit: tuple, sampler: str, **fields) -> dict:
    frame_id, k, seed = unit
    return {"frame": frame_id, "k": k, "seed": seed, "sampler": sampler, **fields}


def _failure(unit: tuple, sampler: str, exc: BaseException, stage: str) -> dict:
    return _entry(
        unit,
        sampler,
        status="failed",
        stage=stage,
        error=f"{type(exc).__name__}: {exc}",
        traceback=traceback.format_exc(limit=4),
    )


@dataclass
class SampleDatasetJob:
    """The per-frame work of :func:`sample_dataset` for an executor; travels as the config alone."""

    config: SampleDatasetConfig

    def check(self) -> None:
        """Refuse an unknown sampler, or an option it does not take, before anything is drawn."""
        check_sampler_spec(self.config.sampler)

    def open(self) -> FrameSampler:
        self.check()
        return FrameSampler(self.config)

    def lost(self, unit: tuple, message: str) -> dict:
        return _entry(
            unit,
            self.config.sampler,
            status="failed",
            stage="worker",
            error=f"{WorkerLostError.__name__}: {message}",
            traceback=None,
        )


class FrameSampler:
    """One worker's dataset; ``run(task)`` yields ``(unit, entry)``, the entry holding the archive."""

    def __init__(self, config: SampleDatasetConfig):
        self.config, self._dataset = config, None

    def run(self, task: FrameTask) -> Iterator[tuple[tuple, dict]]:
        config = self.config
        if self._dataset is None:
            self._dataset = open_configured_dataset(config)
        try:
            frame, normals, _ = prepare_frame(self._dataset, task.position, config.sample_from)
            if frame.id != task.frame_id:
                raise ConfigError(f"dataset returned frame {frame.id!r} at the position of {task.frame_id!r}")
        except Exception as exc:
            for unit in task.units:
                yield unit, _failure(unit, config.sampler, exc, "load")
            return
        for unit in task.units:
            _, k, seed = unit
            try:
                drawn = draw_unit_sample(frame, normals, k, config.sampler, seed, config.sample_from)
            except Exception as exc:
                yield unit, _failure(unit, config.sampler, exc, "sample")
                continue
            data = npz_bytes(_sample_arrays(drawn, frame.id, k, seed, config.sampler))
            yield (
                unit,
                _entry(
                    unit,
                    config.sampler,
                    status="ok",
                    k_drawn=drawn.k,
                    weights=drawn.weights is not None,
                    npz=data,
                ),
            )


# ----------------------------------------------------------------------------- the run
@dataclass
class SampleDatasetResult:
    """What :func:`sample_dataset` did: the manifest's content and the units written now."""

    manifest: dict
    n_run: int
    out_dir: Path
    #: Logged files found missing or changed on disk (not the logged sha256), drawn again.
    n_redone: int = 0

    @property
    def n_failed(self) -> int:
        return len(self.manifest["failed"])


def sample_dataset(config: SampleDatasetConfig, out_dir, executor=None) -> SampleDatasetResult:
    """Write (or complete) the sparse inputs of ``config`` into ``out_dir`` (see the module doc)."""
    started = time.time()
    with run_folder(
        SampleDatasetJob(config),
        config.dataset_options.get("path"),
        out_dir,
        executor,
        owner="sample-dataset",
    ) as (
        session,
        out,
    ):
        log = ResultsStore(out / LOG_FILE, check=sample_entry_problem, kind="sample entry")
        _check_compatible(config, out, bool(log.records()))
        frames = select_frames(open_configured_dataset(config), config)
        _check_names(frames)
        with atomic_write(out / SETTINGS_FILE) as tmp:
            tmp.write_text(json.dumps(config.fixed_settings(), indent=2, sort_keys=True) + "\n")
        done, stale = _complete_units(log.records(), out)
        todo = [
            FrameTask(pos, fid, tuple(u for u in config.units(fid) if u not in done)) for pos, fid in frames
        ]
        todo = [t for t in todo if t.units]
        n_pending = sum(len(t.units) for t in todo)
        with tqdm(
            total=n_pending,
            unit="file",
            disable=not config.progress,
            desc="sample-dataset",
            dynamic_ncols=True,
        ) as bar:
            for entry in session.run(todo):
                unit = (entry["frame"], entry["k"], entry["seed"])
                if unit in done:
                    continue
                done.add(unit)
                log.append(write_unit(out, entry))
                bar.update(1)
                if postfix := session.progress():
                    bar.set_postfix(postfix, refresh=False)
        executed_on = session.describe()
        session.close()
        entries = [e for i, e in enumerate(log.records()) if i not in stale]  # appends come after
        manifest = build_manifest(config, [fid for _, fid in frames], entries)
        run = {
            "command": list(config.command) if config.command else sys.argv,
            "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started)),
            "wall_time_s": time.time() - started,
            "units": {
                "in_grid": sum(len(config.units(f)) for _, f in frames),
                "run_now": n_pending,
                "redone_missing_or_changed": len(stale),
            },
            "executor": executed_on,
        }
        _write_together(
            out,
            {
                MANIFEST_FILE: json.dumps(manifest, indent=2) + "\n",
                RUN_FILE: json.dumps(run, indent=2, default=str) + "\n",
            },
        )
        return SampleDatasetResult(manifest, n_pending, out, len(stale))


def _write_together(out: Path, texts: dict[str, str]) -> None:
    """Write the files ``{name: text}`` of ``out`` all, or none of them."""
    report = OutputSet()
    files = {name: report.file(out / name, name) for name in texts}
    report.check()
    with report.commit() as staged:
        for name, text in texts.items():
            staged[files[name]].write_text(text)


def write_unit(out: Path, entry: dict) -> dict:
    """Move a finished unit's archive into place; return its log entry (without the bytes)."""
    entry = dict(entry)
    data = entry.pop("npz", None)
    if data is None:
        return entry
    name = unit_file(entry["frame"], entry["k"], entry["seed"])
    archive = OutputSet()  # the folder was checked; the commit moves the file into place whole
    target = archive.file(out / name, f"sample file {name}")
    with archive.commit() as staged:
        staged[target].write_bytes(data)
    return {**entry, "file": name, "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def _complete_units(entries: list[dict], out: Path) -> tuple[set, set]:
    """The units with a logged archive on disk at the unit's own path whose bytes are the logged
    ones (size and sha256), and the positions in ``entries`` of the successful entries whose
    file is missing or no longer holds them (changed on disk: the unit is drawn again).

    Only a unit's last successful entry counts: an earlier one describes a file since replaced.
    """
    last: dict[tuple, int] = {}
    for i, e in enumerate(entries):
        if e["status"] == "ok":
            last[(e["frame"], e["k"], e["seed"])] = i
    done, stale = set(), set()
    for unit, i in last.items():
        e = entries[i]
        path = out / e["file"]
        if e["file"] != unit_file(*unit):
            continue
        if path.is_file() and path.stat().st_size == e["bytes"] and _sha256(path) == e["sha256"]:
            done.add(unit)
        else:
            stale.add(i)
    return done, stale


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def build_manifest(config: SampleDatasetConfig, frame_ids: list[str], entries: list[dict]) -> dict:
    """The settings, the frames, and the last entry of every unit of the grid, in grid order."""
    latest: dict[tuple, dict] = {}
    for e in entries:
        unit = (e["frame"], e["k"], e["seed"])
        if e.get("status") == "ok" or latest.get(unit, {}).get("status") != "ok":
            latest[unit] = e
    grid = [u for f in frame_ids for u in config.units(f)]
    files, failed = [], []
    for unit in grid:
        e = latest.get(unit)
        if e is None:
            continue
        if e.get("status") == "ok":
            files.append(
                {
                    key: e[key]
                    for key in ("file", "frame", "k", "seed", "k_drawn", "weights", "bytes", "sha256")
                }
            )
        else:
            failed.append({key: e.get(key) for key in ("frame", "k", "seed", "stage", "error")})
    return {
        **config.fixed_settings(),
        "ks": list(config.ks),
        "seeds": list(config.seeds),
        "frames": frame_ids,
        "arrays": {
            "depth": "(H, W) float32 metres, 0 = not drawn",
            "rows": "(K,) int64, draw order",
            "cols": "(K,) int64, draw order",
            "weights": "(H, W) float32 sampler scores; absent when the sampler has none",
        },
        "files": files,
        "failed": failed,
    }


def _check_compatible(config: SampleDatasetConfig, out: Path, has_entries: bool) -> None:
    path = out / SETTINGS_FILE
    if not has_entries:
        return
    if not path.is_file():
        raise ConfigError(f"{out} has {LOG_FILE} but no {SETTINGS_FILE}; use another --out")
    stored, wanted = read_settings(path), config.fixed_settings()
    for settings in (stored, wanted):  # geometry:beta=1 is geometry: the default spelt out
        if isinstance(settings.get("sampler"), str):
            settings["sampler"] = resolved_sampler_spec(settings["sampler"])
    changed = changed_settings(stored, wanted, FIXED_SETTINGS)
    if changed:
        details = "; ".join(changed)
        raise ConfigError(
            f"{out} holds samples made with other settings ({details}); "
            "use another --out, or the original settings to resume"
        )


def _check_names(frames: list[tuple[int, str]]) -> None:
    """Refuse frames whose folders would be one, or would be a file of the run's own."""
    seen: dict[str, str] = {}
    for _, frame_id in frames:
        if _safe(frame_id) in _OWN_FILES:
            raise ConfigError(
                f"frame {frame_id!r} would write into {_safe(frame_id)!r}, a file of sample-dataset's own; "
                "leave that frame out (--frames) or rename it"
            )
        other = seen.setdefault(_safe(frame_id), frame_id)
        if other != frame_id:
            raise ConfigError(f"frames {other!r} and {frame_id!r} would share the folder {_safe(frame_id)!r}")
