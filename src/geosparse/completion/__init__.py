"""Depth-completion backends: RGB + sparse depth → dense depth.

- :mod:`.registry`: :class:`CompletionBackend`, :func:`register_backend`, :func:`get_backend`,
  :func:`check_backend_spec`, :func:`complete`, :func:`check_inputs`; it knows no backend.
- :mod:`.interpolation`: ``nearest`` and ``linear``.
- :mod:`.colorization`: ``colorization`` (Levin et al.'s image-guided optimisation).
- :mod:`.learned`: ``learned``, the project's own network (:mod:`geosparse.learn`) with the
  model shipped in the package.
- :mod:`.marigold`: ``marigold-dc``, the paper's model.
- :mod:`.torch_module`: ``torch-module``, a PyTorch network of one's own
  (:class:`~.torch_module.TorchModuleBackend`; docs/plugins.md).

``learned``, ``marigold-dc`` and ``torch-module`` import torch (and diffusers) when their
backend is built, so importing this package does not load them.

Importing this package imports the backend modules, which register their backends; a new
backend module joins the import list below.
"""

from . import colorization, interpolation, learned, marigold, torch_module  # noqa: F401  (they register their backends)
from .registry import (
    BACKENDS,
    Completion,
    CompletionBackend,
    available_backends,
    check_backend_spec,
    check_completion,
    check_inputs,
    complete,
    complete_with_uncertainty,
    get_backend,
    register_backend,
)
from .torch_module import TorchModuleBackend

__all__ = [
    "BACKENDS",
    "TorchModuleBackend",
    "CompletionBackend",
    "Completion",
    "complete_with_uncertainty",
    "register_backend",
    "get_backend",
    "available_backends",
    "check_backend_spec",
    "check_completion",
    "complete",
    "check_inputs",
]
