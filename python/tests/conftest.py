"""Shared helpers of the Python package's tests: the repository's scenes, the
``rayvis`` binary (``RAYVIS_BIN``, set by scripts/test-python), one trained model
for the whole session, and the PyTorch requirement."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCENES = ROOT / "scenes"
CUBE = SCENES / "cube.toml"
SPHERE = SCENES / "sphere.toml"
BUNNY = SCENES / "bunny.toml"


def rayvis_cli(*arguments: str) -> subprocess.CompletedProcess:
    binary = os.environ.get("RAYVIS_BIN")
    if not binary:
        pytest.fail("RAYVIS_BIN must name the rayvis binary (scripts/test sets it)")
    return subprocess.run([binary, *arguments], cwd=ROOT, capture_output=True, text=True)


def require_torch():
    """``torch``, or a failure: these tests run wherever the suite runs
    (scripts/test-python installs torch with scripts/torch-env). Only
    ``RAYVIS_SKIP_TORCH=1`` turns them into skips."""
    try:
        import torch
    except ImportError as error:
        if os.environ.get("RAYVIS_SKIP_TORCH") == "1":
            pytest.skip("RAYVIS_SKIP_TORCH=1: the torch tests are skipped", allow_module_level=True)
        pytest.fail(
            f"torch cannot be imported ({error}): scripts/test-python installs it with "
            "scripts/torch-env; set RAYVIS_SKIP_TORCH=1 to skip the torch tests"
        )
    return torch


@pytest.fixture(scope="session")
def trained_model(tmp_path_factory) -> Path:
    """``best.safetensors`` of one short ``rayvis train`` run on the sphere."""
    run = tmp_path_factory.mktemp("train") / "run"
    cli = rayvis_cli(
        "train", str(SPHERE), "-o", str(run), "--epochs", "1", "--train-samples", "8192",
        "--val-samples", "2048", "--threads", "2",
    )
    assert cli.returncode == 0, cli.stderr
    return run / "best.safetensors"
