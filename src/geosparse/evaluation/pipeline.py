"""One evaluation, end to end: the runner's records, then the report and figures made from them.

:func:`run_evaluation` evaluates (or resumes) the units of a config into an output folder
(:mod:`~geosparse.evaluation.runner`) on an executor (:mod:`geosparse.executors`: this process
by default, or Ray workers with :class:`geosparse.distributed.RayExecutor`), rebuilds the report
from ``results.jsonl`` alone (:mod:`~geosparse.evaluation.report`), so an interrupted and
resumed run reports exactly what an uninterrupted one does, and draws the figures
(:mod:`~geosparse.evaluation.figures`). The folder stays locked until all of it is written.
The driver (this process) is the only writer of the folder, whatever the executor.

The output folder is checked before any work (:class:`~geosparse.outputs.OutputSet`); a run
that fails before its first result removes the folder it created. The figures come first, then
summary.csv, summary.md and run.json are written together, or none of them. When no unit
succeeded there are no figures; the tables say so and run.json is written all the same.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..executors import Executor

import time

from ..outputs import OutputSet
from .config import EvaluationConfig
from .figures import write_figures
from .report import RUN_FILE, TABLE_FILES, Summary, build_summary, write_run_json, write_tables
from .runner import EvaluationJob, evaluate_pending, run_folder

__all__ = ["run_evaluation"]


def run_evaluation(
    config: EvaluationConfig, out_dir: str | os.PathLike, executor: Executor | None = None
) -> Summary:
    """Run (or resume) the evaluation into ``out_dir``; write its report and figures.

    ``executor`` runs the frames (default :class:`~geosparse.executors.LocalExecutor`); the
    records, and so the report, do not depend on it. Returns the
    :class:`~geosparse.evaluation.report.Summary` built from ``results.jsonl``; its ``files``
    name summary.csv, summary.md, the figures and run.json.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from geosparse.evaluation import EvaluationConfig, run_evaluation
    >>> config = EvaluationConfig(
    ...     dataset="synthetic", dataset_options={"frames": 2, "width": 32, "height": 24},
    ...     ks=(20,), samplers=("uniform", "geometry"), backends=("nearest",), seeds=(0,),
    ...     figures=0, plots=False, progress=False,
    ... )
    >>> summary = run_evaluation(config, Path(tempfile.mkdtemp()) / "run")  # 2 frames × 2 samplers
    >>> summary.n_succeeded, summary.n_failed, [row["sampler"] for row in summary.rows]
    (4, 0, ['uniform', 'geometry'])
    """
    started = time.time()
    with run_folder(EvaluationJob(config), config.dataset_options.get("path"), out_dir, executor) as (
        session,
        out,
    ):
        run = evaluate_pending(config, out, session)
        executed_on = session.describe()
        session.close()  # the workers are not needed for the report
        frame_ids = [fid for _, fid in run.frames]
        summary = build_summary(run.records, config, frame_ids)
        summary.out_dir = out
        figures = (
            write_figures(summary, config, run.dataset, run.frames, out / "figures")
            if summary.n_succeeded
            else []
        )
        report = OutputSet()
        files = {name: report.file(out / name, name) for name in (*TABLE_FILES, RUN_FILE)}
        report.check()
        with report.commit() as written:
            write_tables(summary, config, frame_ids, {name: written[files[name]] for name in TABLE_FILES})
            write_run_json(
                written[files[RUN_FILE]],
                config,
                summary,
                run.records,
                frame_ids,
                started=started,
                n_run=run.n_run,
                executor=executed_on,
            )
        summary.files = {name: out / name for name in TABLE_FILES}
        summary.files["figures"] = figures
        summary.files[RUN_FILE] = out / RUN_FILE
        return summary
