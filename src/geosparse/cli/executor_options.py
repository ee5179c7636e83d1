"""``--executor local|ray`` and the Ray options, shared by the commands that run per frame."""

from __future__ import annotations

import argparse

from ..errors import ConfigError
from ..executors import EXECUTORS
from ..limits import MAX_PROCESSES
from .common import count

__all__ = ["add_executor_arguments", "build_executor"]

_RAY_ONLY = ("ray_address", "gpus_per_worker", "cpus_per_worker")


def add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("where the frames run")
    group.add_argument(
        "--executor",
        default="local",
        help="local: on this machine (default): in worker processes for runs of 64 units or more "
        "when CPUs are idle, else in this process (docs/speed.md); ray: on Ray workers "
        "(pip install 'geosparse[ray]'; a local Ray instance unless --ray-address is given); "
        f"one of {EXECUTORS.describe()}",
    )
    group.add_argument(
        "--ray-address",
        help="Ray cluster to join: auto (the one 'ray start' began here), HOST:PORT of its head node, "
        "or ray://HOST:10001 (needs ray[client]); default: RAY_ADDRESS, else a new Ray instance here",
    )
    group.add_argument(
        "--workers",
        type=count(1, MAX_PROCESSES),
        help=f"worker processes, 1 to {MAX_PROCESSES} (local; 1 = this process; default: one per idle "
        "CPU for runs of 64 units or more on 2 frames or more, each with one thread) or Ray workers "
        "(default: as many as the cluster's CPUs and GPUs hold)",
    )
    group.add_argument("--gpus-per-worker", type=float, help="GPUs each Ray worker reserves (default 0)")
    group.add_argument("--cpus-per-worker", type=float, help="CPUs each Ray worker reserves (default 1)")


def build_executor(args: argparse.Namespace):
    """The executor the options ask for (:data:`~geosparse.executors.EXECUTORS`); the Ray one is
    imported only when asked for."""
    given = {name: getattr(args, name) for name in _RAY_ONLY if getattr(args, name) is not None}
    workers = {"workers": args.workers} if args.workers is not None else {}
    if args.executor != "ray":
        if given:
            flags = ", ".join(f"--{name.replace('_', '-')}" for name in given)
            raise ConfigError(f"{flags} only apply with --executor ray")
        return EXECUTORS.build(args.executor, **(workers if args.executor == "local" else {}))
    options = {"address": given.pop("ray_address", None), **given, **workers}
    return EXECUTORS.build("ray", **options)  # Ray loads only here; its absence is an ExecutorError
