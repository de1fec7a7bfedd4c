"""Which dtype the HAM's big matmuls run in on this CPU (`matmul: auto | float32 | bfloat16`).

bfloat16 pays only where the CPU multiplies bf16 matrices natively (Intel AMX, where the
bfloat16 default was chosen); on an AVX2-only CPU the same training step ran ~6x slower in
bfloat16 than in float32 (benchmarks/train_speed.py). `auto` therefore asks torch, once per
process, what the CPU can do and never times anything: the choice is a property of the
hardware, not of how busy the machine was at start-up. The weights, LSTM state, gradients
and optimizer stay float32 in both dtypes, so the choice changes a trained model only by
rounding noise and is not part of its fingerprint (ham_learning.resume.fingerprint).
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable
from dataclasses import dataclass

import torch

SETTINGS = ("auto", "float32", "bfloat16")
DTYPES = {"float32": torch.float32, "bfloat16": torch.bfloat16}


@dataclass(frozen=True)
class CpuArithmetic:
    """What torch reports about this CPU's matrix units."""

    capability: str  # torch.backends.cpu.get_cpu_capability(): DEFAULT, AVX2, AVX512, ...
    amx_bf16: bool   # AMX tiles (AMX-BF16): native bf16 matrix multiply
    avx512_bf16: bool  # AVX512-BF16 dot products (vector, not matrix units)

    @property
    def native_bf16(self) -> bool:
        """bf16 matrix units: AMX. AVX512-BF16 alone has only vector dot products; it is
        not counted (no CPU of that kind has been measured faster in bf16 here)."""
        return self.amx_bf16

    def describe(self) -> str:
        return (f"CPU capability {self.capability}, AMX-BF16 {'yes' if self.amx_bf16 else 'no'}"
                f", AVX512-BF16 {'yes' if self.avx512_bf16 else 'no'}")


def _probe(name: str) -> bool:
    """torch.cpu's feature check `name` (cpuinfo's, as oneDNN sees the CPU); False where
    this torch lacks it."""
    import torch.cpu

    fn: Callable[[], bool] | None = getattr(torch.cpu, name, None)
    try:
        return bool(fn()) if fn is not None else False
    except RuntimeError:
        return False


@functools.cache
def cpu_arithmetic() -> CpuArithmetic:
    """This process's CPU, as torch reports it (read once)."""
    return CpuArithmetic(capability=str(torch.backends.cpu.get_cpu_capability()),
                         amx_bf16=_probe("_is_amx_tile_supported"),
                         avx512_bf16=_probe("_is_avx512_bf16_supported"))


@dataclass(frozen=True)
class MatmulChoice:
    """A `matmul` setting resolved on this CPU: `dtype` is what the rollout multiplies in."""

    setting: str
    dtype: str
    cpu: CpuArithmetic

    @property
    def reason(self) -> str:
        if self.setting != "auto":
            return f"set to {self.setting} ({self.cpu.describe()})"
        why = ("native bf16 matrix units" if self.dtype == "bfloat16"
               else "no native bf16 matrix units")
        return f"auto: {why} ({self.cpu.describe()})"

    def to_dict(self) -> dict[str, str]:
        """For the training metrics."""
        return {"setting": self.setting, "dtype": self.dtype, "reason": self.reason,
                "cpu_capability": self.cpu.capability}


def resolve_matmul(setting: str, cpu: CpuArithmetic | None = None) -> MatmulChoice:
    """`auto` -> bfloat16 where the CPU has native bf16 matrix units, float32 elsewhere; an
    explicit dtype is kept (a user who asks for bfloat16 on AVX2 gets it, slowly)."""
    if setting not in SETTINGS:
        raise ValueError(f"matmul must be one of {SETTINGS}, got {setting!r}")
    cpu = cpu or cpu_arithmetic()
    if setting == "auto":
        return MatmulChoice(setting, "bfloat16" if cpu.native_bf16 else "float32", cpu)
    return MatmulChoice(setting, setting, cpu)


def inference_context(dtype: str) -> contextlib.AbstractContextManager:
    """Where the agent runs the model step by step (nn.Linear / nn.LSTMCell): bfloat16
    autocast on a bf16 choice, nothing on float32 (the float32 path is unchanged)."""
    if dtype not in DTYPES:
        raise ValueError(f"matmul dtype must be one of {tuple(DTYPES)}, got {dtype!r}")
    if dtype == "float32":
        return contextlib.nullcontext()
    return torch.autocast("cpu", dtype=DTYPES[dtype])
