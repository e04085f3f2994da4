"""``cpu_kernels.cpp``: the realtime planner's hot spots as compiled CPU ops.

- :func:`small_attention`: a plan attends over 8 steps of 4 heads of 32 dims. PyTorch's fused
  attention kernel spends a fixed ~4.5 µs per (scene, head) there, and the merged-head products of
  :func:`planrl.models.denoiser._merged_head_attention` waste three quarters of their arithmetic on
  masked pairs. The op keeps each (scene, head) in registers.
- :func:`add_layer_norm` and :func:`bias_relu_`: after each product, a transformer layer's bias,
  residual and norm (or bias and ReLU) in one pass over the rows, where PyTorch makes two to four.
- :func:`lean_chain` (``lean_chain.cpp``): a whole DDIM plan of the lean denoiser in one op, its
  products into buffers allocated once and the row kernels above called directly. At batch 1 the
  traced graph's ~350 calls per plan cost more than their arithmetic (3.8 -> 2.9 ms, interleaved).

They are built with ``torch.utils.cpp_extension`` the first time they are asked for (~30 s on 2 cores,
a C++ compiler needed), then loaded from :func:`build_directory`. The build targets the vector width
PyTorch found on this CPU, named into the folder, so that a cache shared by two machines never runs
one's code on the other. Each op
is float32 on the CPU, and inference only (no autograd).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import logging
import os
import re
import shutil
import sys
import tempfile
import threading
import warnings
from collections.abc import Iterator
from pathlib import Path

import torch
from torch import Tensor

from planrl.errors import ConfigError

SOURCE = Path(__file__).with_name("cpu_kernels.cpp")
#: every file of the build: the row kernels and their ops, their header, the whole-plan op
SOURCES = (SOURCE, SOURCE.with_suffix(".h"), SOURCE.with_name("lean_chain.cpp"))
_log = logging.getLogger(__name__)
# two threads that build at once would register the op namespace twice
_build_lock = threading.Lock()

#: compiler flags per :func:`torch.backends.cpu.get_cpu_capability` (others build with none)
_ARCH_FLAGS = {
    "AVX2": ["-mavx2", "-mfma"],
    "AVX512": ["-mavx2", "-mfma", "-mavx512f", "-mavx512vl", "-mavx512bw", "-mavx512dq"],
}


def _flags(capability: str) -> list[str]:
    # -fopenmp-simd: the row reductions vectorise (#pragma omp simd) without -ffast-math
    return ["-O3", "-fopenmp-simd", *_ARCH_FLAGS.get(capability, [])]


def build_directory(capability: str) -> Path:
    """Where the build for ``capability`` lives: under ``TORCH_EXTENSIONS_DIR`` (default
    ``~/.cache/torch_extensions``), one folder per Python, torch install, vector width and source, since
    a library built against one torch does not load into another, and two checkouts with different
    sources must never load each other's."""
    root = Path(os.environ.get("TORCH_EXTENSIONS_DIR", "~/.cache/torch_extensions")).expanduser()
    torch_tag = re.sub(r"\W", "_", torch.__version__)
    python_tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    parts = [*(path.read_bytes() for path in SOURCES), " ".join(_flags(capability)).encode()]
    key = hashlib.sha256(b"\0".join([*parts, torch.__file__.encode()])).hexdigest()[:10]
    return root / f"{python_tag}_torch{torch_tag}" / f"planrl_cpu_kernels_{capability.lower()}_{key}"


@contextlib.contextmanager
def _exclusive(folder: Path) -> Iterator[None]:
    """Hold an OS lock on ``folder`` while building and loading. The OS drops it when its process dies,
    so a ``lock`` file of cpp_extension's found while holding it was left by a killed build (on which
    cpp_extension would wait forever), and is removed."""
    try:
        import fcntl
    except ImportError:  # Windows: cpp_extension's own lock file only
        yield
        return
    with open(folder / "planrl.lock", "w") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            _log.info("waiting for another process's build of planrl's CPU kernels in %s", folder)
            fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            leftover = folder / "lock"
            if leftover.exists():
                _log.warning("removing %s, left by a build that did not finish", leftover)
                leftover.unlink(missing_ok=True)
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _build() -> None:
    from torch.utils import cpp_extension  # seconds to import: only where the kernels are asked for

    capability = torch.backends.cpu.get_cpu_capability()
    folder = build_directory(capability)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:  # a read-only home (some CI runners): the system's temporary folder instead
        folder = Path(tempfile.gettempdir()) / "planrl_torch_extensions" / folder.parent.name / folder.name
        _log.info("building in %s: the extensions folder is not writable", folder)
        folder.mkdir(parents=True, exist_ok=True)
    with _exclusive(folder):
        if not (folder / f"{folder.name}.so").exists():
            _log.info("building planrl's CPU kernels once (~30 s) in %s", folder)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # cpp_extension's notes on compiler versions and ABI tags
            cpp_extension.load(
                folder.name,
                [str(path) for path in SOURCES if path.suffix == ".cpp"],
                extra_cflags=_flags(capability),
                build_directory=str(folder),
                is_python_module=False,
            )


def _first_error(err: BaseException) -> str:
    """The compiler's first ``error:`` line of a failed build, else the exception's last line."""
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    errors = [line for line in lines if "error:" in line]
    if errors:
        return errors[0]
    return lines[-1] if lines else repr(err)


def toolchain_missing() -> str | None:
    """What a build here lacks (the C++ compiler cpp_extension runs, ``$CXX`` or c++; ninja), or None."""
    compiler = os.environ.get("CXX", "c++")
    if not shutil.which(compiler.split()[0] if compiler.strip() else "c++"):
        return f"no C++ compiler {compiler!r} on PATH (install g++, or set CXX)"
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


def _inference_only(name: str, *tensors: Tensor) -> None:
    # only CPU kernels are registered: under autograd they would give wrong or no gradients silently
    if torch.is_grad_enabled() and any(t.requires_grad for t in tensors):
        raise ConfigError(
            f"cpu_kernels.{name} is inference only (no autograd): call it under torch.no_grad() or "
            "torch.inference_mode()"
        )


def small_attention(qkv: Tensor, bias: Tensor, steps: int, heads: int) -> Tensor:
    """Self-attention of every scene's ``steps`` rows of ``qkv`` (scenes·steps, 3·heads·head_dim), an
    in-projection's output before its ``bias`` (3·heads·head_dim) is added, rows ``[q | k | v]`` as
    ``nn.MultiheadAttention`` writes them; returns the heads side by side (scenes·steps,
    heads·head_dim), equal to ``F.scaled_dot_product_attention`` to float rounding."""
    _inference_only("small_attention", qkv, bias)
    return torch.ops.planrl.small_attention(qkv, bias, steps, heads)


def add_layer_norm(
    x: Tensor, residual: Tensor, shift: Tensor, weight: Tensor, bias: Tensor, eps: float
) -> Tensor:
    """``F.layer_norm(x + residual + shift, (d,), weight, bias, eps)`` for rows (n, d), in one pass."""
    _inference_only("add_layer_norm", x, residual, shift, weight, bias)
    return torch.ops.planrl.add_layer_norm(x, residual, shift, weight, bias, eps)


def bias_relu_(x: Tensor, bias: Tensor) -> Tensor:
    """``x.add_(bias).relu_()`` for contiguous rows (n, d), in one pass; returns ``x``. ``bias`` must
    not overlap ``x``."""
    _inference_only("bias_relu_", x, bias)
    out = torch.ops.planrl.bias_relu_(x, bias)
    if not x.is_inference():
        torch.autograd.graph.increment_version(x)  # written in place, as autograd must know
    return out


def lean_chain(
    noise: Tensor,
    coef: Tensor,
    cond: list[tuple[Tensor, Tensor]],
    concat_weights: list[Tensor],
    layers: list[Tensor],
    heads: int,
    eps: list[float],
) -> Tensor:
    """A whole DDIM chain of :meth:`TransformerConcatLinear.lean` in one op (``lean_chain.cpp``), from
    its noise (K+1, B, T, P), the folded update's ``coef`` (K, 3) and the per-plan ``cond`` of
    :meth:`~planrl.models.denoiser.TransformerConcatLinear.lean_conditions`; the weights as
    :meth:`~planrl.models.denoiser.TransformerConcatLinear.lean_weights` lists them. Returns x_0."""
    gates, shifts = [g for g, _ in cond], [s for _, s in cond]
    _inference_only("lean_chain", noise, coef, *gates, *shifts, *concat_weights, *layers)
    return torch.ops.planrl.lean_chain(noise, coef, gates, shifts, concat_weights, layers, heads, eps)
