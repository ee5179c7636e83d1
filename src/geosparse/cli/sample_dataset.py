"""``geosparse sample-dataset``: the sparse inputs of a whole dataset, one .npz per frame, K and seed.

Writes OUT/<frame>/k<K>_seed<S>.npz (sparse depth in float32 metres, the pixel rows and cols,
the sampler's weights when it has any), OUT/manifest.json (settings, frames, files, failures)
and OUT/samples.jsonl (the log that a second run resumes from). A unit draws exactly the
sparse input that ``geosparse evaluate`` draws for the same frame, K, sampler and seed. Exit
code 0 when every unit was written, 1 when some failed (listed in the manifest), 2 on a
usage error. --out is checked before any work: not a file, not the dataset's --path, writable.
"""

from __future__ import annotations

import sys

from ..defaults import DEFAULT_SAMPLER
from ..limits import MAX_COUNT, MAX_SEED
from .common import command_outputs
from .evaluate import EXIT_UNITS_FAILED, add_dataset_arguments, dataset_options, frame_ids
from .executor_options import add_executor_arguments, build_executor
from .preflight import Problems, check_dataset, check_sampler_specs, config_problem
from .vocabulary import add_list_flag, add_single_flag, numbers, seed_list


def add_parser(subparsers, summary: str) -> None:
    p = subparsers.add_parser(
        "sample-dataset",
        help=summary,
        description=__doc__,
    )
    add_dataset_arguments(p)
    add_single_flag(
        p,
        "--sampler",
        default=DEFAULT_SAMPLER,
        help=f"sampler spec (default {DEFAULT_SAMPLER}), e.g. uniform, geometry (the paper's), "
        "geometry:beta=2",
    )
    p.add_argument(
        "--k",
        action="append",
        required=True,
        metavar="K",
        help=f"number of sparse points, 1 to {MAX_COUNT}; repeat the flag or separate with commas",
    )
    add_list_flag(
        p,
        "--seeds",
        metavar="SEED",
        help=f"sampling seeds, each 0 to {MAX_SEED}, repeatable or comma-separated (default 0)",
    )
    p.add_argument("--out", required=True, help="output folder (completed when it holds samples)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_executor_arguments(p)
    p.set_defaults(func=run)


def build_config(args):
    from ..evaluation.sample_dataset import SampleDatasetConfig

    return SampleDatasetConfig(
        dataset=args.dataset,
        dataset_options=dataset_options(args),
        sampler=args.sampler,
        ks=numbers(args.k, "--k"),
        seeds=seed_list(args.seeds or ["0"]),
        frames=frame_ids(args),
        limit=args.limit,
        sample_from=args.sample_from,
        command=["geosparse", *sys.argv[1:]],
        progress=not args.no_progress,
    )


def run(args) -> int:
    from ..evaluation.sample_dataset import MANIFEST_FILE, sample_dataset

    problems = Problems()
    outputs = command_outputs(args, "path")
    folder = outputs.folder(args.out, "--out", owner="sample-dataset")
    with problems.check():
        outputs.check()
    check_dataset(problems, args.dataset, args.path)
    check_sampler_specs(problems, [args.sampler])
    config = config_problem(problems, lambda: build_config(args))
    executor = config_problem(problems, lambda: build_executor(args))
    problems.raise_any()
    with outputs.commit() as staged:
        result = sample_dataset(config, staged[folder], executor=executor)
    files = result.manifest["files"]
    if result.n_redone:
        print(
            f"note: {result.n_redone} files logged in {args.out}/samples.jsonl were missing or no longer "
            "matched their sha256 (changed on disk); they were drawn and written again"
        )
    print(
        f"wrote {result.n_run} units now; {args.out} holds {len(files)} files; see {args.out}/{MANIFEST_FILE}"
    )
    if result.n_failed:
        print(
            f"error: {result.n_failed} units failed; see 'failed' in {args.out}/{MANIFEST_FILE}",
            file=sys.stderr,
        )
        return EXIT_UNITS_FAILED
    return 0
