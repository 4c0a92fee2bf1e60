"""Helpers shared by the benchmark scripts: argument parsing, one-core pinning, JSON output."""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")


def parser(description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--json", action="store_true", help="print one JSON object of the figures as the last line")
    return p


def pin_to_one_core() -> int | None:
    """Run this process (and the software rasteriser's threads it starts) on one core."""
    if hasattr(os, "sched_setaffinity"):
        core = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {core})
        return core
    return None


def machine() -> dict[str, Any]:
    return {"python": sys.version.split()[0], "machine": platform.machine(), "cpus": os.cpu_count()}


def emit(figures: dict[str, Any], as_json: bool) -> None:
    if as_json:
        print(json.dumps(figures))
