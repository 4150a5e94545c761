"""What machine this is: CPU model and features, torch's CPU capability, threads and GPU.

Benchmarks put :func:`machine` into every result, since speed figures mean nothing without the
machine (the same step took 1.0× to 2.7× as long on two 2-core CPUs). :func:`native_bf16`
decides ``precision="auto"``.
"""

from __future__ import annotations

import datetime
import os
import platform
from typing import Any

import torch

_NATIVE_BF16_FLAGS = ("avx512_bf16", "amx_bf16")


def _cpuinfo(key: str) -> str | None:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith(key):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def cpu_flags() -> set[str]:
    """The CPU's feature flags from ``/proc/cpuinfo`` (empty where there is none)."""
    return set((_cpuinfo("flags") or "").split())


def cpu_model() -> str:
    return _cpuinfo("model name") or platform.processor() or platform.machine()


def native_bf16(device: torch.device, flags: set[str] | None = None) -> bool:
    """Whether ``device`` runs bf16 matrix products natively: CUDA with bf16 support, or a
    CPU with AVX512-BF16 or AMX. Elsewhere bf16 autocast is emulated (13× slower than fp32
    on an AVX2 AMD EPYC)."""
    if device.type == "cuda":
        return torch.cuda.is_available() and torch.cuda.is_bf16_supported()
    if device.type != "cpu":
        return False
    return any(f in (cpu_flags() if flags is None else flags) for f in _NATIVE_BF16_FLAGS)


def machine() -> dict[str, Any]:
    """The record every benchmark result carries."""
    flags = cpu_flags()
    gpu = None
    if torch.cuda.is_available():
        props = torch.cuda.get_device_properties(0)
        gpu = {"name": props.name, "memory_gib": round(props.total_memory / 2**30, 1),
               "count": torch.cuda.device_count()}
    return {
        "cpu": cpu_model(),
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "native_bf16_cpu": any(f in flags for f in _NATIVE_BF16_FLAGS),
        "cores": os.cpu_count(),
        "threads": torch.get_num_threads(),
        "gpu": gpu,
        # Above the threads this process uses: other jobs shared the cores.
        "load_avg_1m": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None,
        "torch": torch.__version__,
        "python": platform.python_version(),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def machine_line(record: dict[str, Any] | None = None, with_load: bool = True) -> str:
    """One line naming the machine, for benchmark printouts and summaries."""
    m = record or machine()
    gpu = f"{m['gpu']['name']} ({m['gpu']['memory_gib']} GiB)" if m["gpu"] else "no GPU"
    return (f"{m['cpu']}, torch CPU capability {m['torch_cpu_capability']}"
            f"{' + native bf16' if m['native_bf16_cpu'] else ''}, {m['cores']} cores, "
            f"{m['threads']} threads, {gpu}, torch {m['torch']}, {m['date'][:10]}"
            + (f", load {m['load_avg_1m']}" if with_load and m.get("load_avg_1m") is not None
               else ""))


def machines_summary(records: list[dict[str, Any] | None]) -> list[str]:
    """Markdown bullets, one per machine that produced ``records`` (``None``: an older result
    without a record), with the range of the 1-minute load average when they were written."""
    groups: dict[str, list[float]] = {}
    for r in records:
        key = machine_line(r, with_load=False) if r else "not recorded"
        groups.setdefault(key, [])
        if r and r.get("load_avg_1m") is not None:
            groups[key].append(r["load_avg_1m"])
    return [f"- {k}" + (f"; load average {min(v):.1f}–{max(v):.1f} as runs finished" if v else "")
            for k, v in sorted(groups.items())]
