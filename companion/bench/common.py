"""What every benchmark command shares: the machine it ran on, and how results come out."""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path

import numpy as np

from . import torch_cbf


def publish(table: str, result: dict, json_path: Path | None) -> None:
    """Print the table; write the full result as JSON."""
    print()
    print(table)
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(result, indent=2))
        print(f"\nwrote {json_path}")


def machine_info() -> dict:
    info: dict = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "processor": _cpu_model(),
        "cpus": os.cpu_count(),
        "numpy": np.__version__,
        "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"),
    }
    try:
        import osqp

        info["osqp"] = osqp.__version__
    except Exception:  # pragma: no cover
        pass
    if torch_cbf.available():
        import torch

        info["torch"] = torch.__version__
        info["torch_threads"] = torch.get_num_threads()
    return info


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()
