"""The default sampler, in one place: every entry point that draws takes it from here.

``geosparse.sample()``, ``geosparse.torch.sample()``, ``SparseDepthTransform``, and the command
line's ``sample``, ``sample-dataset`` and ``train`` default to :data:`DEFAULT_SAMPLER`;
``evaluate`` compares it with :data:`BASELINE_SAMPLER` and :data:`PAPER_SAMPLER` unless told
otherwise (tests/test_defaults.py checks that they all agree).
"""

from __future__ import annotations

#: The sampler used unless told otherwise: reliability-weighted Poisson-disk sampling. In the
#: sampler study (scripts/sampler_study.py, docs/study/report.md) it had the lowest completion
#: MAE of all samplers, 8–31% below uniform at every K, in every setting (synthetic true depth,
#: simulated Kinect, real Kinect frames; linear and colorization backends), while the paper's
#: ``geometry`` sampler (β = 2) was 2–48% above uniform.
DEFAULT_SAMPLER = "poisson-disk:weight=geometry"

#: The paper's sampler (draws ∝ cos^β θ, docs/method.md): one name away, ``sampler="geometry"``.
PAPER_SAMPLER = "geometry"

#: The reference every comparison includes: every valid pixel equally likely.
BASELINE_SAMPLER = "uniform"

#: What ``geosparse evaluate`` compares unless told otherwise.
COMPARED_SAMPLERS = (BASELINE_SAMPLER, PAPER_SAMPLER, DEFAULT_SAMPLER)

__all__ = ["DEFAULT_SAMPLER", "PAPER_SAMPLER", "BASELINE_SAMPLER", "COMPARED_SAMPLERS"]
