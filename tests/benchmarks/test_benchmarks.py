"""Benchmark scripts run, print one JSON object last, and show the effects they measure."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def run_json(script: str, *args: str) -> dict:
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), *args, "--json"], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_env_step_reports_every_robot():
    figures = run_json("env_step.py", "--steps", "60")
    for robot in ("widowx", "franka", "sawyer"):
        assert figures[f"{robot}_steps_per_s"] > 0
        assert 0 < figures[f"{robot}_ik_median_ms"] <= figures[f"{robot}_ik_p99_ms"]


def test_ik_reach_reports_rates():
    figures = run_json("ik_reach.py", "--targets", "40")
    assert figures["franka_spread0.5_rate"] >= 0.95 and figures["sawyer_spread0.5_rate"] >= 0.95


def test_action_interpretation_reproduces_widowx_worst(tmp_path):
    png = tmp_path / "err.png"
    figures = run_json("action_interpretation.py", "--seeds", "1", "--png", str(png))
    assert png.stat().st_size > 10_000
    # The paper's ordering on pick/place: WidowX > Sawyer > Franka.
    assert figures["pick_place_order"] == "widowx > sawyer > franka"
    # On the 6-DoF shelf motion the WidowX is still worst; Sawyer vs Franka is close there
    # (docs/BENCHMARKS.md reports it as measured).
    assert figures["shelf_order"].startswith("widowx")


@pytest.mark.parametrize("script", ["env_step.py", "ik_reach.py", "action_interpretation.py", "render.py", "collect.py", "expert_success.py", "train.py"])
def test_benchmark_help(script):
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), "--help"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "--json" in proc.stdout


def test_collect_benchmark_reports_rates():
    figures = run_json("collect.py", "--episodes", "2", "--repeats", "1")
    assert figures["demos"] == 6 and figures["demos_per_min"] > 0
    assert figures["disk_cache_frames_per_s"] > figures["files_frames_per_s"] * 0.5


def test_train_benchmark_reports_rates():
    figures = run_json("train.py", "--updates", "4", "--windows", "1")
    assert figures["bc_updates_per_s"]["channels_last"]["median"] > 0
    assert figures["contrastive_updates_per_s"]["contiguous"]["median"] > 0
    assert 0 < figures["inference_ms"]["p50"] <= figures["inference_ms"]["p99"]
