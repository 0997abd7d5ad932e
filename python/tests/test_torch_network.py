"""The PyTorch network of scripts/torch_network.py (what
scripts/bench-training-torch times) is rayvis's: loaded from a rayvis model
file of each built-in preset, it gives rayvis's own logits (``rayvis.Model``)
on the same rays, within ``TOLERANCE``, and the same classification. Like the
other torch tests, these fail where torch is missing unless RAYVIS_SKIP_TORCH=1."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import BUNNY, ROOT, SPHERE, rayvis_cli, require_torch

import rayvis

torch = require_torch()
sys.path.insert(0, str(ROOT / "scripts"))
import torch_network  # noqa: E402

# rayvis folds batch norm into the weights, evaluates the octaves by
# double-angle recurrences (error below 3e-6) and sums in its own order:
# float32 rounding, scaled by the logit.
TOLERANCE = 1e-4


def preset_model(tmp_path_factory, scene: Path, preset: str) -> Path:
    """``best.safetensors`` of a one-epoch run of ``preset`` on ``scene``."""
    run = tmp_path_factory.mktemp(f"torch-network-{preset}") / "run"
    cli = rayvis_cli(
        "train", str(scene), "-o", str(run), "--preset", preset, "--epochs", "1",
        "--train-samples", "16384", "--val-samples", "2048", "--threads", "2",
    )
    assert cli.returncode == 0, cli.stderr
    return run / "best.safetensors"


@pytest.mark.parametrize("preset", ["thesis", "fast", "accurate"])
def test_the_torch_network_gives_rayvis_logits(tmp_path_factory, preset):
    model = preset_model(tmp_path_factory, BUNNY if preset == "accurate" else SPHERE, preset)
    scene = rayvis.load_scene(BUNNY if preset == "accurate" else SPHERE)
    x, _ = scene.sample_rows(0, 4000, seed=3)
    expected = rayvis.Model.load(str(model)).logits(x)
    network, metadata = torch_network.load_model(model)
    assert metadata["preset"] == preset
    with torch.no_grad():
        logits = network(torch.from_numpy(x)).numpy()
    difference = np.abs(logits - expected)
    assert np.all(difference <= TOLERANCE * (1.0 + np.abs(expected))), difference.max()
    # The same answers wherever the logit is not within rounding of the boundary.
    decided = np.abs(expected) > TOLERANCE
    assert np.array_equal((logits > 0)[decided], (expected > 0)[decided])
    if network.grid is not None:
        # The grid's features matter to these logits (so the check covers them):
        # without the table they move far beyond the tolerance.
        with torch.no_grad():
            network.table.zero_()
            without = network(torch.from_numpy(x)).numpy()
        assert np.abs(without - expected).max() > 10 * TOLERANCE * (1.0 + np.abs(expected).max())


def test_the_grid_layout_is_rayvis_s():
    # The accurate preset's grid (src/nn/preset.rs): N_l = ⌊4·1.6ˡ⌋, dense levels
    # while (N + 1)³ ≤ 2¹⁶, hashed ones of 2¹⁶ entries: the closed-form count.
    spec = {"levels": 8, "features": 2, "base_resolution": 4, "growth": 1.6,
            "log2_table": 16, "points": 4}
    layout = torch_network.GridLayout(spec)
    resolutions = [level[0] for level in layout.levels]
    assert resolutions == [4, 6, 10, 16, 26, 41, 67, 107]
    dense = sum((n + 1) ** 3 for n in resolutions[:5])
    assert [level[3] for level in layout.levels] == [False] * 5 + [True] * 3
    assert layout.entries == dense + 3 * 2**16
