"""``small_attention.cpp``: self-attention over the planner's few future steps as one compiled op.

A plan attends over 8 steps of 4 heads of 32 dims. PyTorch's fused attention kernel spends a fixed
~4.5 µs per (scene, head) there, and the merged-head products of
:func:`planrl.models.denoiser._merged_head_attention` waste three quarters of their arithmetic on
masked pairs. The C++ op keeps each (scene, head) in registers. ``make bench`` measured it at ~1.1-1.2x
the merged-head plan at batch 1,024 and 5.1 -> 4.0 ms at batch 1 (interleaved A/B, session notes of
2026-12-18).

It is built with ``torch.utils.cpp_extension`` the first time it is asked for (~25 s on 2 cores, a C++
compiler needed), then loaded from the cache (``TORCH_EXTENSIONS_DIR``, by default
``~/.cache/torch_extensions``). The build targets the vector width PyTorch found on this CPU, named
into the extension, so that a cache shared by two machines never runs one's code on the other.
"""

from __future__ import annotations

import functools
import logging
import shutil
import warnings
from pathlib import Path

import torch
from torch import Tensor

from planrl.errors import ConfigError

SOURCE = Path(__file__).with_name("small_attention.cpp")
_log = logging.getLogger(__name__)

#: compiler flags per :func:`torch.backends.cpu.get_cpu_capability` (others build with none)
_ARCH_FLAGS = {
    "AVX2": ["-mavx2", "-mfma"],
    "AVX512": ["-mavx2", "-mfma", "-mavx512f", "-mavx512vl", "-mavx512bw", "-mavx512dq"],
}


def _build() -> None:
    from torch.utils import cpp_extension  # seconds to import: only where the kernel is asked for

    capability = torch.backends.cpu.get_cpu_capability()
    flags = _ARCH_FLAGS.get(capability, [])
    _log.info("building planrl's attention kernel once (~25 s; cached under TORCH_EXTENSIONS_DIR)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # cpp_extension's notes on compiler versions and ABI tags
        cpp_extension.load(
            f"planrl_small_attention_{capability.lower()}",
            [str(SOURCE)],
            extra_cflags=["-O3", *flags],
            is_python_module=False,
        )


@functools.lru_cache(maxsize=1)
def why_unavailable() -> str | None:
    """Build or load the op once per process: None when it is there, else why it is not."""
    if not hasattr(torch.ops.planrl, "small_attention"):
        if not (shutil.which("c++") or shutil.which("g++")):
            return "no C++ compiler on PATH (install g++)"
        try:
            _build()
        except (RuntimeError, OSError, ImportError) as err:
            return f"the build failed: {str(err).strip().splitlines()[-1] if str(err).strip() else err!r}"
    return None


def available() -> bool:
    """Whether the op is built (building it now if need be)."""
    return why_unavailable() is None


def require() -> None:
    """Build the op, or raise one :class:`ConfigError` that says why it cannot be."""
    why = why_unavailable()
    if why is not None:
        raise ConfigError(f"planrl's attention kernel ({SOURCE.name}) is unavailable: {why}")


def small_attention(qkv: Tensor, steps: int, heads: int) -> Tensor:
    """Self-attention of every scene's ``steps`` rows of ``qkv`` (scenes·steps, 3·heads·head_dim),
    rows as ``nn.MultiheadAttention``'s in-projection writes them ``[q | k | v]``; returns the heads
    side by side (scenes·steps, heads·head_dim), equal to ``F.scaled_dot_product_attention`` to float
    rounding. Float32 on the CPU; :func:`require` first."""
    return torch.ops.planrl.small_attention(qkv, steps, heads)
