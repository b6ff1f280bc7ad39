"""FLOP accounting for training (as nanoGPT's ``estimate_mfu``): the FLOPs of one step counted by
PyTorch's ``FlopCounterMode`` (matmuls, convolutions, attention: the arithmetic that matters), the
machine's peak measured by a short GEMM probe (cached per CPU, thread count and dtype), and the
utilisation = achieved FLOP/s / peak."""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

import torch
from torch.utils.flop_counter import FlopCounterMode

CACHE = Path(os.environ.get("LIVEHPS_CACHE", Path.home() / ".cache" / "livehps")) / "gemm_peak.json"


def count_flops(step: Callable[[], object]) -> tuple[object, int]:
    """Run ``step`` (forward and backward) under a FLOP counter -> (its result, FLOPs)."""
    with FlopCounterMode(display=False) as counter:
        result = step()
    return result, int(counter.get_total_flops())


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def measure_peak(dtype: torch.dtype = torch.float32, size: int = 1024, seconds: float = 0.3) -> float:
    """FLOP/s of a square ``size`` GEMM in ``dtype`` on this machine's current torch threads."""
    generator = torch.Generator().manual_seed(0)  # never the global generator: training must not depend on the cache
    a = torch.randn(size, size, generator=generator).to(dtype)
    b = torch.randn(size, size, generator=generator).to(dtype)
    torch.mm(a, b)  # warm-up (and AMX / oneDNN initialisation for bf16)
    count, started = 0, time.perf_counter()
    while time.perf_counter() - started < seconds:
        torch.mm(a, b)
        count += 1
    return 2 * size**3 * count / (time.perf_counter() - started)


def peak_flops(dtype: torch.dtype = torch.float32, cache: Path = CACHE) -> float:
    """The measured GEMM peak (FLOP/s), cached per (CPU, threads, dtype, torch version)."""
    key = f"{_cpu_name()}|{torch.get_num_threads()}|{dtype}|{torch.__version__}"
    try:
        known = json.loads(cache.read_text())
    except (OSError, ValueError):
        known = {}
    if key not in known:
        known[key] = measure_peak(dtype)
        try:
            cache.parent.mkdir(parents=True, exist_ok=True)
            cache.write_text(json.dumps(known, indent=1))
        except OSError:
            pass  # a read-only home: measure again next time
    return float(known[key])


class Throughput:
    """Per-stage FLOPs per window (counted on the stage's first step) and running figures."""

    def __init__(self, peak: float):
        self.peak = peak
        self.flops_per_window: dict[str, float] = {}
        self.windows: dict[str, int] = {}
        self.seconds: dict[str, float] = {}

    def record(self, stage: str, windows: int, seconds: float) -> dict[str, float]:
        """Add one step; returns its windows/s, GFLOP/s and utilisation (0-1)."""
        self.windows[stage] = self.windows.get(stage, 0) + windows
        self.seconds[stage] = self.seconds.get(stage, 0.0) + seconds
        achieved = self.flops_per_window.get(stage, 0.0) * windows / max(seconds, 1e-9)
        return {"windows_per_s": windows / max(seconds, 1e-9), "gflops": achieved / 1e9,
                "utilisation": achieved / self.peak}  # fmt: skip

    def summary(self) -> dict[str, dict[str, float]]:
        """Per stage and over every stage: windows/s, FLOPs per window, GFLOP/s, utilisation."""
        rows = {}
        for stage, windows in self.windows.items():
            flops = self.flops_per_window.get(stage, 0.0)
            rate = windows / max(self.seconds[stage], 1e-9)
            rows[stage] = {"windows": windows, "seconds": self.seconds[stage], "windows_per_s": rate,
                           "gflop_per_window": flops / 1e9, "gflops": flops * rate / 1e9,
                           "utilisation": flops * rate / self.peak}  # fmt: skip
        total_seconds = sum(self.seconds.values())
        total_flops = sum(self.flops_per_window.get(s, 0.0) * w for s, w in self.windows.items())
        total_windows = sum(self.windows.values())
        rows["schedule"] = {"windows": total_windows, "seconds": total_seconds,
                            "windows_per_s": total_windows / max(total_seconds, 1e-9),
                            "gflop_per_window": total_flops / max(total_windows, 1) / 1e9,
                            "gflops": total_flops / max(total_seconds, 1e-9) / 1e9,
                            "utilisation": total_flops / max(total_seconds, 1e-9) / self.peak,
                            "peak_gflops": self.peak / 1e9}  # fmt: skip
        return rows
