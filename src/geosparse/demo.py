"""The demo: the sampling experiment on synthetic rooms, with and without a realistic sensor.

:func:`run_demo` runs the evaluation harness (:func:`~geosparse.evaluation.run_evaluation`)
on the ``synthetic`` dataset twice, under the ``gt`` protocol (sample from the true depth,
the paper's setting) and the ``sensor`` protocol (sample from the simulated Kinect's raw
depth, evaluate on the truth), and writes into ``out_dir``:

- ``gt/`` and ``sensor/``: each a complete, resumable evaluation folder (results.jsonl,
  summary.md/csv, run.json, figures/ with error-vs-K plots and qualitative panels);
- ``scene.png``: one scene with its materials, the simulated sensor's holes and the
  reliability map the geometry sampler computes from the sensor depth;
- ``summary.md``: both tables, the error of the sampled input values, and links.

Running it again with the same ``out_dir`` resumes and only rebuilds the reports.
"""

from __future__ import annotations

import importlib.util
import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .datasets.synthetic_rooms import PROTOCOLS, SyntheticDataset
from .errors import ConfigError
from .evaluation import EvaluationConfig, run_evaluation
from .limits import check_count, check_seed_value
from .outputs import OutputSet
from .scenes.figures import save_scene_png

__all__ = ["DemoConfig", "DemoResult", "run_demo", "default_backends"]

PROTOCOL_TITLES = {
    "gt": "Protocol `gt`: sampled from the true depth (the paper's setting)",
    "sensor": "Protocol `sensor`: sampled from the simulated Kinect depth, evaluated on the truth",
}


def default_backends() -> tuple[str, ...]:
    """``learned`` (the shipped network) and ``colorization``; ``colorization`` alone, with a
    warning, where torch is not installed."""
    if all(importlib.util.find_spec(name) for name in ("torch", "safetensors")):
        return ("learned", "colorization")
    warnings.warn(
        "the learned backend needs torch (pip install 'geosparse[torch]'); the demo runs colorization only",
        stacklevel=2,
    )
    return ("colorization",)


@dataclass
class DemoConfig:
    """What the demo runs. The defaults are the issue's: 24 scenes, K ∈ {100, 200, 300, 500},
    ``uniform`` vs ``geometry``, the shipped ``learned`` network beside ``colorization``, both
    protocols; frames are 160×120 and one seed per frame so that it finishes in a few minutes
    on two cores."""

    frames: int = 24
    seed: int = 0
    ks: Sequence[int] = (100, 200, 300, 500)
    samplers: Sequence[str] = ("uniform", "geometry")
    backends: Sequence[str] = field(default_factory=default_backends)
    seeds: Sequence[int] = (0,)
    width: int = 160
    height: int = 120
    protocols: Sequence[str] = PROTOCOLS
    figures: int = 3
    bootstrap_resamples: int = 10000
    picture_size: tuple[int, int] = (640, 480)
    command: Sequence[str] | None = None
    progress: bool = True

    def __post_init__(self) -> None:
        self.protocols = tuple(self.protocols)
        unknown = [p for p in self.protocols if p not in PROTOCOLS]
        if unknown or not self.protocols:
            raise ConfigError(
                f"demo protocols must be among {', '.join(PROTOCOLS)}, got {list(self.protocols)}"
            )
        self.figures = check_count(self.figures, "figures", low=0)
        self.frames = check_count(self.frames, "frames")
        self.seed = check_seed_value(self.seed)
        SyntheticDataset(**self.dataset_options(self.protocols[0]))  # its checks, before any work

    def dataset_options(self, protocol: str) -> dict:
        return {
            "frames": int(self.frames),
            "seed": int(self.seed),
            "protocol": protocol,
            "width": int(self.width),
            "height": int(self.height),
        }


@dataclass
class DemoResult:
    """Summaries per protocol, the files written and the wall time (s) of each part."""

    summaries: dict
    out_dir: Path
    files: dict = field(default_factory=dict)
    seconds: dict = field(default_factory=dict)

    @property
    def n_failed(self) -> int:
        return sum(s.n_failed for s in self.summaries.values())


def run_demo(config: DemoConfig, out_dir) -> DemoResult:
    """Run (or resume) the demo into ``out_dir``; see the module docstring for what it writes.

    ``scene.png`` and ``summary.md`` are written together at the end, or neither.
    """
    outputs = OutputSet()
    folder = outputs.folder(out_dir, "demo folder", owner="demo")
    scene_png = outputs.file(Path(out_dir) / "scene.png", "scene picture")
    summary_md = outputs.file(Path(out_dir) / "summary.md", "demo summary")
    outputs.check()
    with outputs.commit() as staged:
        return _run(config, staged[folder], staged, scene_png, summary_md)


def _run(config: DemoConfig, out: Path, staged, scene_png, summary_md) -> DemoResult:
    result = DemoResult({}, out)
    for protocol in config.protocols:
        start = time.perf_counter()
        evaluation = EvaluationConfig(
            dataset="synthetic",
            dataset_options=config.dataset_options(protocol),
            ks=config.ks,
            samplers=config.samplers,
            backends=tuple(config.backends),
            seeds=config.seeds,
            figures=config.figures,
            bootstrap_resamples=config.bootstrap_resamples,
            command=config.command,
            progress=config.progress,
        )
        result.summaries[protocol] = run_evaluation(evaluation, out / protocol)
        result.seconds[protocol] = time.perf_counter() - start
    start = time.perf_counter()
    write_scene_picture(config, staged[scene_png])
    result.seconds["scene picture"] = time.perf_counter() - start
    staged[summary_md].write_text(summary_markdown(config, result))
    result.files = {"scene.png": scene_png.path, "summary.md": summary_md.path}
    return result


def write_scene_picture(config: DemoConfig, path: Path) -> Path:
    """Frame 0 of the demo's dataset, rendered at ``config.picture_size``, as a PNG."""
    dataset = SyntheticDataset(**config.dataset_options("sensor"))
    width, height = config.picture_size
    scene, raw = dataset.scene(0, width=width, height=height)
    return save_scene_png(path, scene, raw, title=f"{dataset.frame_id(0)} at {width}×{height}")


def _protocol_section(protocol: str, summary) -> str:
    """The protocol's own report without its title line, its figures linked."""
    body = summary.files["summary.md"].read_text().split("\n", 1)[1].strip()
    body = body.replace("\n## ", "\n### ")
    figures = [Path(p) for p in summary.files.get("figures", [])]
    links = "\n".join(f"- [{p.name}]({protocol}/figures/{p.name})" for p in figures)
    plots = "\n".join(
        f"![{p.name}]({protocol}/figures/{p.name})" for p in figures if p.name.startswith("error_vs_k")
    )
    return f"## {PROTOCOL_TITLES[protocol]}\n\n{body}\n\n{plots}\n\nFigures:\n\n{links}\n"


def input_error_table(summaries: dict) -> str:
    """Markdown table of the mean error (m) of the K sampled input values against the truth:
    one row per protocol, K and sampler (the summary has one per backend too; the inputs are
    the same for every backend)."""
    lines = [
        "| protocol | K | sampler | input MAE (m) | input RMSE (m) |",
        "|---|---|---|---|---|",
    ]
    seen = set()
    for protocol, summary in summaries.items():
        for row in summary.rows:
            if (protocol, row["k"], row["sampler"]) in seen:
                continue
            seen.add((protocol, row["k"], row["sampler"]))
            mae, rmse = row.get("mean_input_mae", math.nan), row.get("mean_input_rmse", math.nan)
            if protocol == "gt":
                mae = rmse = 0.0  # sampled from the truth itself
            lines.append(f"| {protocol} | {row['k']} | {row['sampler']} | {_fmt(mae)} | {_fmt(rmse)} |")
    return "\n".join(lines) + "\n"


def summary_markdown(config: DemoConfig, result: DemoResult) -> str:
    parts = [
        "# geosparse demo: geometry-aware vs uniform sparse depth on synthetic rooms\n",
        f"{config.frames} procedural scenes (seed {config.seed}) at {config.width}×{config.height}, "
        f"K ∈ {{{', '.join(str(k) for k in config.ks)}}}, samplers {', '.join(config.samplers)}, "
        f"backends {', '.join(f'`{b}`' for b in config.backends)}, seeds {list(config.seeds)}. Errors in "
        "metres against the true depth.\n",
        "![scene](scene.png)\n",
        "`scene.png`: a scene, its materials, the simulated Kinect's raw depth with its holes, the "
        "reliability cos^β θ the geometry sampler computes from that depth, and the sensor's error.\n",
    ]
    for protocol, summary in result.summaries.items():
        parts.append(_protocol_section(protocol, summary))
    parts += [
        "## Error of the sampled input values\n",
        "Mean over frames of the MAE / RMSE of the K sampled depths against the true depth: "
        "whether a sampler picks pixels the sensor measured well (0 under `gt`).\n",
        input_error_table(result.summaries),
        "## Wall time\n",
        "\n".join(f"- {name}: {seconds:.1f} s" for name, seconds in result.seconds.items()) + "\n",
    ]
    return "\n".join(parts)


def _fmt(value: float) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value:.4f}"
