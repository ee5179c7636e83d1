"""``geosparse demo``: uniform vs geometry-aware sampling on synthetic rooms, both protocols.

Runs the evaluation on procedural scenes (no data needed) once sampling from the true depth
(``gt``, the paper's setting) and once from a simulated Kinect's raw depth (``sensor``),
completes them with the shipped ``learned`` network and with ``colorization``, prints both tables and the
error of the sampled input values, and writes OUT/summary.md,
OUT/scene.png and one evaluation folder per protocol (OUT/gt, OUT/sensor). Running the same
command again resumes. Exit code 1 when some units failed, 2 on a usage error.
"""

from __future__ import annotations

import sys

from ..limits import MAX_COUNT
from .common import command_outputs, count, frame_size, seed
from .vocabulary import add_list_flag, numbers, seed_list, split_specs, words

EXIT_UNITS_FAILED = 1


def add_parser(subparsers, summary: str) -> None:
    p = subparsers.add_parser("demo", help=summary, description=__doc__)
    p.add_argument("--out", default="demo-output", help="output folder (default demo-output; resumed)")
    p.add_argument(
        "--frames",
        type=count(),
        default=24,
        help=f"number of synthetic scenes, 1 to {MAX_COUNT} (default 24)",
    )
    p.add_argument("--seed", type=seed, default=0, help="scene seed, >= 0: which rooms (default 0)")
    add_list_flag(
        p,
        "--k",
        metavar="K",
        help="numbers of sparse points, repeatable or comma-separated (default 100,200,300,500)",
    )
    add_list_flag(
        p,
        "--sampler",
        help="sampler spec, repeatable (default uniform geometry: the paper's comparison; "
        "--samplers is the same flag)",
    )
    add_list_flag(
        p, "--backend", help="completion backend spec, repeatable (default learned and colorization)"
    )
    add_list_flag(
        p,
        "--seeds",
        metavar="SEED",
        help="sampling seeds per frame, repeatable or comma-separated (default 0)",
    )
    p.add_argument("--size", default="160x120", help="frame size WxH (default 160x120; larger is slower)")
    add_list_flag(
        p, "--protocol", metavar="gt|sensor", help="gt, sensor or both, repeatable (default gt sensor)"
    )
    p.add_argument(
        "--figures",
        type=count(0),
        default=3,
        help=f"scenes with qualitative panels, 0 to {MAX_COUNT} (default 3)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def build_config(args):
    from ..demo import DemoConfig, default_backends

    width, height = frame_size(args.size)
    backends = split_specs(args.backend) if args.backend else default_backends()
    return DemoConfig(
        frames=args.frames,
        seed=args.seed,
        ks=numbers(args.k or ["100,200,300,500"], "--k"),
        samplers=split_specs(args.sampler or ["uniform;geometry"]),
        backends=backends,
        seeds=seed_list(args.seeds or ["0"]),
        width=width,
        height=height,
        protocols=words(args.protocol or ["gt", "sensor"]),
        figures=args.figures,
        command=["geosparse", *sys.argv[1:]],
        progress=not args.no_progress,
    )


def run(args) -> int:
    from ..demo import input_error_table, run_demo

    outputs = command_outputs(args)
    folder = outputs.folder(args.out, "--out", owner="demo")
    outputs.check()
    config = build_config(args)
    with outputs.commit() as staged:
        result = run_demo(config, staged[folder])
    for protocol, summary in result.summaries.items():
        print(f"=== protocol {protocol} ===")
        print(summary.files["summary.md"].read_text().split("\n", 1)[1].strip())
        print()
    print("=== error of the sampled input values [m] ===")
    print(input_error_table(result.summaries))
    print(", ".join(f"{name} {seconds:.1f} s" for name, seconds in result.seconds.items()))
    print(
        f"wrote {result.files['summary.md']}, {result.files['scene.png']} and "
        f"{', '.join(f'{args.out}/{p}/' for p in result.summaries)}"
    )
    if result.n_failed:
        print(f"error: {result.n_failed} units failed; see {args.out}/*/summary.md", file=sys.stderr)
        return EXIT_UNITS_FAILED
    return 0
