"""``cpu_kernels.cpp``: the realtime planner's hot spots as compiled CPU ops.

- :func:`small_attention`: a plan attends over 8 steps of 4 heads of 32 dims. PyTorch's fused
  attention kernel spends a fixed ~4.5 µs per (scene, head) there, and the merged-head products of
  :func:`planrl.models.denoiser._merged_head_attention` waste three quarters of their arithmetic on
  masked pairs. The op keeps each (scene, head) in registers.
- :func:`add_layer_norm` and :func:`bias_relu_`: after each product, a transformer layer's bias,
  residual and norm (or bias and ReLU) in one pass over the rows, where PyTorch makes two to four.

They are built with ``torch.utils.cpp_extension`` the first time they are asked for (~30 s on 2 cores,
a C++ compiler needed), then loaded from :func:`build_directory`. The build targets the vector width
PyTorch found on this CPU, named into the folder, so that a cache shared by two machines never runs
one's code on the other. Each op
is float32 on the CPU, and inference only (no autograd).
"""

from __future__ import annotations

import functools
import logging
import os
import re
import shutil
import sys
import threading
import time
import warnings
from pathlib import Path

import torch
from torch import Tensor

from planrl.errors import ConfigError

SOURCE = Path(__file__).with_name("cpu_kernels.cpp")
_log = logging.getLogger(__name__)
# two threads that build at once would register the op namespace twice
_build_lock = threading.Lock()
#: a build takes ~30 s: a lock file older than this was left by a build that was killed
STALE_LOCK_S = 600.0

#: compiler flags per :func:`torch.backends.cpu.get_cpu_capability` (others build with none)
_ARCH_FLAGS = {
    "AVX2": ["-mavx2", "-mfma"],
    "AVX512": ["-mavx2", "-mfma", "-mavx512f", "-mavx512vl", "-mavx512bw", "-mavx512dq"],
}


def build_directory(capability: str) -> Path:
    """Where the build for ``capability`` lives: under ``TORCH_EXTENSIONS_DIR`` (default
    ``~/.cache/torch_extensions``), one folder per Python, torch version and vector width, since a
    library built against one torch does not load into another."""
    root = Path(os.environ.get("TORCH_EXTENSIONS_DIR", "~/.cache/torch_extensions")).expanduser()
    torch_tag = re.sub(r"\W", "_", torch.__version__)
    python_tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    return root / f"{python_tag}_torch{torch_tag}" / f"planrl_cpu_kernels_{capability.lower()}"


def _clear_stale_lock(folder: Path) -> None:
    # cpp_extension waits forever on the lock file of a build that was killed (Ctrl-C, OOM)
    lock = folder / "lock"
    if lock.exists() and time.time() - lock.stat().st_mtime > STALE_LOCK_S:
        _log.warning("removing %s, left by a build that did not finish", lock)
        lock.unlink(missing_ok=True)


def _build() -> None:
    from torch.utils import cpp_extension  # seconds to import: only where the kernels are asked for

    capability = torch.backends.cpu.get_cpu_capability()
    folder = build_directory(capability)
    folder.mkdir(parents=True, exist_ok=True)
    _clear_stale_lock(folder)
    _log.info("building planrl's CPU kernels once (~30 s) in %s", folder)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # cpp_extension's notes on compiler versions and ABI tags
        cpp_extension.load(
            folder.name,
            [str(SOURCE)],
            # -fopenmp-simd: the row reductions vectorise (#pragma omp simd) without -ffast-math
            extra_cflags=["-O3", "-fopenmp-simd", *_ARCH_FLAGS.get(capability, [])],
            build_directory=str(folder),
            is_python_module=False,
        )


def _first_error(err: BaseException) -> str:
    """The compiler's first ``error:`` line of a failed build, else the exception's last line."""
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    errors = [line for line in lines if "error:" in line]
    return (errors or lines or [repr(err)])[0 if errors else -1]


def toolchain_missing() -> str | None:
    """What a build here lacks (a C++ compiler, ninja), or None."""
    if not (shutil.which("c++") or shutil.which("g++")):
        return "no C++ compiler on PATH (install g++)"
    from torch.utils import cpp_extension

    if not cpp_extension.is_ninja_available():
        return "no ninja on PATH (pip install ninja)"
    return None


@functools.lru_cache(maxsize=1)
def _why_unavailable() -> str | None:
    if not hasattr(torch.ops.planrl, "small_attention"):
        missing = toolchain_missing()
        if missing:
            return missing
        try:
            _build()
        except (RuntimeError, OSError, ImportError) as err:
            return f"the build failed: {_first_error(err)}"
    return None


def why_unavailable() -> str | None:
    """Build or load the ops once per process: None when they are there, else why they are not."""
    with _build_lock:
        return _why_unavailable()


def available() -> bool:
    """Whether the ops are built (building them now if need be)."""
    return why_unavailable() is None


def require() -> None:
    """Build the ops, or raise one :class:`ConfigError` that says why they cannot be."""
    why = why_unavailable()
    if why is not None:
        raise ConfigError(f"planrl's CPU kernels ({SOURCE.name}) are unavailable: {why}")


def small_attention(qkv: Tensor, bias: Tensor, steps: int, heads: int) -> Tensor:
    """Self-attention of every scene's ``steps`` rows of ``qkv`` (scenes·steps, 3·heads·head_dim), an
    in-projection's output before its ``bias`` (3·heads·head_dim) is added, rows ``[q | k | v]`` as
    ``nn.MultiheadAttention`` writes them; returns the heads side by side (scenes·steps,
    heads·head_dim), equal to ``F.scaled_dot_product_attention`` to float rounding."""
    return torch.ops.planrl.small_attention(qkv, bias, steps, heads)


def add_layer_norm(
    x: Tensor, residual: Tensor, shift: Tensor, weight: Tensor, bias: Tensor, eps: float
) -> Tensor:
    """``F.layer_norm(x + residual + shift, (d,), weight, bias, eps)`` for rows (n, d), in one pass."""
    return torch.ops.planrl.add_layer_norm(x, residual, shift, weight, bias, eps)


def bias_relu_(x: Tensor, bias: Tensor) -> Tensor:
    """``x.add_(bias).relu_()`` for contiguous rows (n, d), in one pass; returns ``x``."""
    return torch.ops.planrl.bias_relu_(x, bias)
