"""The machine a run is on: CPU model and vector ISA, for run summaries, policy cards and time estimates that only
hold on the same kind of CPU."""

from __future__ import annotations

import functools
import os
import platform
import socket
from pathlib import Path


def _cpuinfo(field: str) -> str | None:
    """The first /proc/cpuinfo line of this field, after its colon (None where there is no such file or line)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(field):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


@functools.cache
def cpu_model() -> str:
    return _cpuinfo("model name") or platform.processor() or platform.machine()


def same_cpu(machine: dict | None) -> bool:
    """Whether a run summary's "machine" was this kind of CPU. The model name alone does not tell: VMs report
    "AMD EPYC" both for AVX2 parts and for AVX-512 ones that run the same config about 1.5x faster."""
    import torch  # here: the sweep CLI needs torch for this only, and only when it estimates

    machine = machine or {}
    return (machine.get("cpu") == cpu_model()
            and machine.get("torch_cpu_capability") == torch.backends.cpu.get_cpu_capability())


def machine_description() -> str:
    """One line for policy cards: host, cores, CPU model, GPU (or none), OS and architecture."""
    gpu = ""
    try:
        import torch  # here: only a card asks for the GPU's name

        if torch.cuda.is_available():
            gpu = f", GPU {torch.cuda.get_device_name(0)}"
    except Exception:  # pragma: no cover
        pass
    return f"{socket.gethostname()}: {os.cpu_count()} cores {cpu_model()}{gpu or ', no GPU'}, {platform.system()} " \
           f"{platform.machine()}"


@functools.cache
def has_amx() -> bool:
    """Whether the CPU has AMX tiles. torch's CPU capability reads "AVX512" both on AMX Xeons and on AVX-512 EPYCs,
    whose bf16 kernels (oneDNN's AMX vs AVX512-BF16 paths) round differently."""
    return "amx_tile" in (_cpuinfo("flags") or "").split()
