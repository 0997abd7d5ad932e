"""rayvis.torch with PyTorch itself: DataLoader workers (fork and spawn),
persistent workers across epochs, rank × worker layouts, a 2-rank
torch.distributed run on the gloo backend, a short training loop, and the
example script. These tests fail, not skip, where torch is missing (only
RAYVIS_SKIP_TORCH=1 skips them)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import CUBE, ROOT, SPHERE, require_torch

import rayvis

torch = require_torch()
import rayvis.torch as rt  # noqa: E402
from torch.utils.data import DataLoader  # noqa: E402

TESTS = Path(__file__).resolve().parent


def row_set(x: np.ndarray) -> set:
    return {row.tobytes() for row in x}


def epoch_rows(loader) -> np.ndarray:
    return torch.cat([x for x, _ in loader]).numpy()


def test_dataloader_workers_stream_disjoint_reproducible_batches():
    data = rt.VisibilityDataset(CUBE, batch_size=512, batches_per_epoch=6, seed=4)
    scene = rayvis.load_scene(CUBE)
    expected_x, expected_y = scene.sample_rows(0, 6 * 512, seed=4)
    for workers in [0, 2]:
        batches = list(DataLoader(data, batch_size=None, num_workers=workers))
        assert len(batches) == 6
        x = torch.cat([b[0] for b in batches]).numpy()
        y = torch.cat([b[1] for b in batches]).numpy()
        order = np.lexsort(x.T[::-1])
        expected_order = np.lexsort(expected_x.T[::-1])
        assert np.array_equal(x[order], expected_x[expected_order]), workers
        assert np.array_equal(y[order], expected_y[expected_order].astype(np.float32))
    data.set_epoch(1)
    fresh = next(iter(data))[0].numpy()
    assert fresh.tobytes() == scene.sample_rows(6 * 512, 512, seed=4)[0].tobytes()


@pytest.mark.parametrize("start_method", ["fork", "spawn"])
def test_set_epoch_reaches_persistent_workers(start_method):
    data = rt.VisibilityDataset(CUBE, batch_size=256, batches_per_epoch=4, seed=8)
    loader = DataLoader(
        data, batch_size=None, num_workers=2, persistent_workers=True,
        multiprocessing_context=start_method,
    )
    scene = rayvis.load_scene(CUBE)
    seen = set()
    for epoch in range(3):
        data.set_epoch(epoch)
        rows = row_set(epoch_rows(loader))
        expected = row_set(scene.sample_rows(epoch * 4 * 256, 4 * 256, seed=8)[0])
        assert rows == expected, f"epoch {epoch} did not draw its own rows"
        assert not rows & seen
        seen |= rows


@pytest.mark.filterwarnings("ignore:This DataLoader will create 4 worker processes")
def test_one_rank_of_four_workers_and_two_ranks_of_two_draw_the_same_rows():
    def drawn(rank: int, world_size: int, workers: int) -> list:
        data = rt.VisibilityDataset(
            CUBE, batch_size=128, batches_per_epoch=8, seed=5, rank=rank, world_size=world_size
        )
        data.set_epoch(2)
        assert len(data) == 8 // world_size
        return [x.numpy() for x, _ in DataLoader(data, batch_size=None, num_workers=workers)]

    one_by_four = drawn(0, 1, 4)
    two_by_two = [drawn(0, 2, 2), drawn(1, 2, 2)]
    assert len(one_by_four) == 8 and [len(r) for r in two_by_two] == [4, 4]
    rows = np.concatenate(one_by_four)
    assert len(row_set(rows)) == len(rows)
    rank_rows = [row_set(np.concatenate(r)) for r in two_by_two]
    assert not rank_rows[0] & rank_rows[1]
    assert row_set(rows) == rank_rows[0] | rank_rows[1]
    expected = rayvis.load_scene(CUBE).sample_rows(2 * 8 * 128, 8 * 128, seed=5)[0]
    assert row_set(rows) == row_set(expected)
    with pytest.raises(ValueError, match="multiple of the world size"):
        rt.VisibilityDataset(CUBE, batches_per_epoch=9, rank=0, world_size=2)
    with pytest.raises(ValueError, match="both"):
        rt.VisibilityDataset(CUBE, rank=1)


def test_ddp_ranks_on_gloo_draw_disjoint_rows_and_step_together(tmp_path):
    environment = dict(os.environ, GLOO_SOCKET_IFNAME="lo")
    ranks = [
        subprocess.Popen(
            [sys.executable, str(TESTS / "ddp_rank.py"), str(CUBE), str(tmp_path / "rendezvous"),
             str(rank), "2", str(tmp_path / f"rank{rank}.npz")],
            cwd=ROOT, env=environment, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )
        for rank in range(2)
    ]
    for rank in ranks:
        out, _ = rank.communicate(timeout=600)
        assert rank.returncode == 0, out
    results = [np.load(tmp_path / f"rank{rank}.npz") for rank in range(2)]
    drawn = [row_set(result["rows"]) for result in results]
    assert not drawn[0] & drawn[1], f"{len(drawn[0] & drawn[1])} rows drawn by both ranks"
    expected = rayvis.load_scene(CUBE).sample_rows(0, 2 * 8 * 256, seed=11)[0]
    assert drawn[0] | drawn[1] == row_set(expected)
    # Each rank took half of each epoch's 8 batches, and DDP kept them in step.
    assert [int(r["steps"]) for r in results] == [8, 8]
    np.testing.assert_array_equal(results[0]["parameters"], results[1]["parameters"])


def test_an_error_in_a_dataloader_worker_comes_back_as_a_rayvis_error():
    data = rt.VisibilityDataset(CUBE, batch_size=64, batches_per_epoch=2, backend="optix")
    with pytest.raises(rayvis.RayvisError, match="backend"):
        next(iter(DataLoader(data, batch_size=None, num_workers=1)))


def test_chord_features_are_the_rays_entry_and_exit_on_the_unit_sphere():
    # Algorithm-1 rays (which all aim at the sphere) and rays in random directions.
    sampled, _ = rayvis.load_scene(SPHERE).sample(2000, seed=2)
    rng = np.random.default_rng(3)
    directions = rng.normal(size=(3000, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    origins = rng.normal(size=(3000, 3))
    origins *= rng.uniform(1.0, 7.0, size=(3000, 1)) / np.linalg.norm(origins, axis=1, keepdims=True)
    x = np.vstack([sampled, np.hstack([origins, directions])]).astype(np.float32)
    features = rt.chord_features(torch.from_numpy(x)).double().numpy()
    entry, exit_point, enters = features[:, :3], features[:, 3:6], features[:, 6] == 1
    origin, direction = x[:, :3].astype(np.float64), x[:, 3:].astype(np.float64)
    # Closed form: the ray enters the unit sphere ahead of its origin iff its line
    # passes within distance 1 of the centre and it points towards it.
    along = np.sum(origin * direction, axis=1)
    distance = np.linalg.norm(origin - along[:, None] * direction, axis=1)
    assert np.array_equal(enters, (distance < 1) & (along < 0))
    assert 0.1 < enters.mean() < 0.9
    for point in [entry[enters], exit_point[enters]]:
        np.testing.assert_allclose(np.linalg.norm(point, axis=1), 1.0, atol=1e-4)
        offset = point - origin[enters]
        # On the ray, ahead of the origin.
        np.testing.assert_allclose(np.cross(offset, direction[enters]), 0.0, atol=2e-4)
        assert (np.sum(offset * direction[enters], axis=1) > 0).all()
    assert (np.sum((exit_point - entry)[enters] * direction[enters], axis=1) > 0).all()
    assert not features[~enters].any()


def test_a_small_torch_mlp_learns_the_stream_beyond_chance():
    torch.manual_seed(0)
    data = rt.VisibilityDataset(SPHERE, batch_size=1024, batches_per_epoch=40, seed=21)
    loader = DataLoader(data, batch_size=None, num_workers=2, persistent_workers=True)
    model = torch.nn.Sequential(
        torch.nn.Linear(7, 64), torch.nn.ReLU(), torch.nn.Linear(64, 64), torch.nn.ReLU(),
        torch.nn.Linear(64, 1),
    )
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-2)
    loss_function = torch.nn.BCEWithLogitsLoss()
    for epoch in range(3):
        data.set_epoch(epoch)
        for x, y in loader:
            loss = loss_function(model(rt.chord_features(x)).squeeze(1), y)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
    # Held-out rays (another seed), labelled by the package's own occluded().
    x, _ = rayvis.load_scene(SPHERE).sample(20_000, seed=99)
    truth = rayvis.load_scene(SPHERE).occluded(x[:, :3], x[:, 3:])
    with torch.no_grad():
        predicted = (model(rt.chord_features(torch.from_numpy(x))).squeeze(1) >= 0).numpy()
    accuracy = float(np.mean(predicted == truth))
    chance = max(truth.mean(), 1 - truth.mean())
    # At most half the error of always answering the majority class.
    assert accuracy >= chance + 0.5 * (1 - chance), (accuracy, chance)


def test_the_example_trains_and_evaluates():
    run = subprocess.run(
        [sys.executable, "python/examples/train_torch.py", "scenes/sphere.toml", "--epochs", "2",
         "--batches-per-epoch", "40", "--test-rays", "20000"],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    last = run.stdout.strip().splitlines()[-1]
    assert last.startswith("accuracy "), run.stdout
    words = last.split()
    accuracy, chance = float(words[1]), float(words[3])
    assert accuracy >= chance + 0.5 * (1 - chance), last
