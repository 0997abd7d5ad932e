"""The Python package against the command line: the same arrays, the same labels,
the same error messages. ``RAYVIS_BIN`` names the ``rayvis`` binary (scripts/test
sets it); the tests run from the repository root's scenes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import CUBE, ROOT, SPHERE, rayvis_cli

import rayvis
from rayvis._stream import slot_batches, worker_batches


def cli_sample(tmp_path: Path, *arguments: str):
    out = tmp_path / "d.npz"
    run = rayvis_cli("sample", *arguments, "-o", str(out), "--threads", "2", "--force")
    assert run.returncode == 0, run.stderr
    with np.load(out) as archive:
        return archive["x"], archive["y"]


def test_sample_equals_the_cli_file_for_the_same_arguments(tmp_path):
    scene = rayvis.load_scene(CUBE)
    for shard in [(0, 1), (1, 3)]:
        x, y = scene.sample(10_000, seed=5, shard=shard)
        file_x, file_y = cli_sample(
            tmp_path, str(CUBE), "-n", "10000", "--seed", "5", "--shard", f"{shard[0]}/{shard[1]}"
        )
        assert x.dtype == np.float32 and x.shape == file_x.shape and x.shape[1] == 6
        assert y.dtype == np.uint8 and y.shape == file_y.shape
        assert x.tobytes() == file_x.tobytes()
        assert y.tobytes() == file_y.tobytes()
    # A light override changes nothing in a dataset (only the occluder enters it).
    moved = rayvis.load_scene(CUBE, light_pos=(0.0, 3.0, 2.0), light_radius=0.5)
    assert moved.sample(2000, seed=5)[0].tobytes() == scene.sample(2000, seed=5)[0].tobytes()


def test_rows_are_functions_of_their_index_on_any_thread_count():
    scene = rayvis.load_scene(CUBE)
    x, y = scene.sample(9000, seed=2, threads=1)
    part_x, part_y = scene.sample_rows(4000, 3000, seed=2, threads=2)
    assert part_x.tobytes() == x[4000:7000].tobytes()
    assert part_y.tobytes() == y[4000:7000].tobytes()
    other_x, _ = scene.sample(9000, seed=3)
    assert other_x.tobytes() != x.tobytes()


def test_occluded_equals_the_cli_labels(tmp_path):
    file_x, file_y = cli_sample(tmp_path, str(SPHERE), "-n", "20000", "--seed", "9")
    scene = rayvis.load_scene(SPHERE)
    for backend in [None, "bvh"]:
        answers = scene.occluded(file_x[:, :3], file_x[:, 3:], backend=backend)
        assert answers.dtype == np.bool_ and answers.shape == (20000,)
        assert np.array_equal(answers.astype(np.uint8), file_y), backend
    # Float64 input is converted; segments shorter than every hit are unoccluded.
    short = scene.occluded(file_x[:, :3].astype(np.float64), file_x[:, 3:], t_max=1e-3)
    assert not short.any()
    # Closed form for the analytic sphere, normalised so that (1 + α)·half-diagonal
    # of its box = r·√3·1.15 = 1, centred at the origin: a ray from (0, 0, 3) down −z
    # reaches its surface at t = 3 − r.
    radius = 1.0 / (1.15 * np.sqrt(3.0))
    origin = np.array([[0.0, 0.0, 3.0]] * 3)
    down = np.array([[0.0, 0.0, -1.0]] * 3)
    ends = np.array([3.0 - radius - 0.01, 3.0 - radius + 0.01, np.inf])
    assert list(scene.occluded(origin, down, t_max=ends)) == [False, True, True]


def test_bad_input_raises_the_cli_message_and_never_crashes(tmp_path):
    assert issubclass(rayvis.RayvisError, ValueError)
    missing = tmp_path / "no_such_scene.toml"
    with pytest.raises(rayvis.RayvisError) as caught:
        rayvis.load_scene(missing)
    assert str(missing) in str(caught.value)
    bad = ROOT / "tests" / "data" / "scenes" / "unknown_key.toml"
    with pytest.raises(rayvis.RayvisError) as caught:
        rayvis.load_scene(bad)
    cli = rayvis_cli("info", str(bad))
    assert cli.returncode == 2
    assert cli.stderr.strip() == f"rayvis: error: {caught.value}"
    scene = rayvis.load_scene(CUBE)
    for origins, directions in [
        (np.zeros((4, 2)), np.zeros((4, 3))),
        (np.zeros((4, 3)), np.zeros((5, 3))),
        (np.zeros(3), np.zeros(3)),
        ([["a", "b", "c"]], [[0, 0, 1]]),
    ]:
        with pytest.raises(rayvis.RayvisError):
            scene.occluded(origins, directions)
    with pytest.raises(rayvis.RayvisError):
        scene.occluded(np.zeros((2, 3)), np.ones((2, 3)), t_max=np.ones(3))
    with pytest.raises(rayvis.RayvisError, match="backend"):
        scene.sample(10, backend="optix")
    with pytest.raises(rayvis.RayvisError, match="--shard"):
        scene.sample(10, shard=(3, 2))
    with pytest.raises(rayvis.RayvisError, match="-n"):
        scene.sample(0)
    with pytest.raises(rayvis.RayvisError, match="light_pos"):
        rayvis.load_scene(CUBE, light_pos=(1.0, 2.0))
    with pytest.raises(rayvis.RayvisError, match="no such model file"):
        rayvis.Model.load(tmp_path / "missing.safetensors")
    garbage = tmp_path / "garbage.safetensors"
    garbage.write_bytes(b"\x00" * 64)
    with pytest.raises(rayvis.RayvisError):
        rayvis.Model.load(garbage)
    # NaN rays are answered "not occluded", as the contract says.
    assert not scene.occluded(np.full((2, 3), np.nan), np.ones((2, 3))).any()


def test_render_shape_backends_and_seed(tmp_path):
    scene = rayvis.load_scene(CUBE)
    width, height = scene.resolution
    image = scene.render(spp=1, seed=3)
    assert image.dtype == np.float32 and image.shape == (height, width, 3)
    assert np.isfinite(image).all() and (image >= 0).all() and image.max() > 0
    assert np.array_equal(image, scene.render(spp=1, seed=3))
    # The BVH renders the same image up to hit-point rounding (relative RMSE, as
    # tests/render_backends.rs checks it).
    bvh = scene.render(spp=1, seed=3, visibility="bvh")
    assert np.sqrt(np.mean((bvh - image) ** 2) / np.mean(image**2)) < 1e-3
    assert not np.array_equal(image, scene.render(spp=1, seed=4))
    with pytest.raises(rayvis.RayvisError, match="--model"):
        scene.render(visibility="neural")


def test_the_exact_mode_renders_the_ground_truths_image(trained_model, tmp_path):
    # A copy of the session's model, calibrated on a small stream so that the
    # render need not make the full calibration itself.
    model = tmp_path / "calibrated.safetensors"
    model.write_bytes(trained_model.read_bytes())
    cli = rayvis_cli(
        "calibrate", str(model), "--scene", str(SPHERE), "--rays", "20000", "--held-out-rays", "2000"
    )
    assert cli.returncode == 0, cli.stderr
    scene = rayvis.load_scene(SPHERE)
    truth = scene.render(spp=1, seed=2)
    exact = scene.render(spp=1, seed=2, visibility="exact", model=str(model))
    assert np.array_equal(exact, truth)
    with pytest.raises(rayvis.RayvisError, match='"exact"'):
        scene.render(visibility="nope")


def test_model_logits_probabilities_and_labels(trained_model):
    model = rayvis.Model.load(trained_model)
    assert model.scene == "sphere"
    scene = rayvis.load_scene(SPHERE)
    x, y = scene.sample(4096, seed=1)
    logits = model.logits(x)
    assert logits.dtype == np.float32 and logits.shape == (4096,)
    np.testing.assert_allclose(model.probabilities(x), 1.0 / (1.0 + np.exp(-logits)), rtol=1e-5, atol=1e-6)
    assert np.array_equal(model.predict(x), (logits >= 0).astype(np.uint8))
    with pytest.raises(rayvis.RayvisError, match=r"\(n, 6\)"):
        model.logits(x[:, :5])
    image = scene.render(spp=1, visibility="neural", model=trained_model)
    assert image.shape[2] == 3 and np.isfinite(image).all()


def test_worker_batches_partition_each_epoch_without_repeats():
    for workers in [1, 2, 3, 5]:
        drawn = [list(worker_batches(2, 7, 100, w, workers)) for w in range(workers)]
        rows = sorted(start for batches in drawn for start, _ in batches)
        assert rows == [1400 + 100 * b for b in range(7)], workers
    assert next(worker_batches(0, 1, 10, 0, 1)) == (0, 10)
    with pytest.raises(ValueError):
        list(worker_batches(0, 1, 10, 2, 2))


def test_ranks_and_workers_partition_each_epoch_the_same_way_for_every_layout():
    # Rank r takes batches b ≡ r (mod R), its workers split those: for each layout
    # every batch of the epoch is drawn exactly once, and each rank draws B / R.
    epoch_rows = [3 * 12 * 50 + 50 * b for b in range(12)]
    for world_size, workers in [(1, 1), (1, 4), (2, 2), (4, 1), (3, 2), (2, 5)]:
        per_rank = []
        for rank in range(world_size):
            drawn = [list(slot_batches(3, 12, 50, rank, world_size, w, workers)) for w in range(workers)]
            per_rank.append(sum(len(batches) for batches in drawn))
            for batches in drawn:
                assert all(count == 50 for _, count in batches)
            per_rank_rows = [start for batches in drawn for start, _ in batches]
            assert len(set(per_rank_rows)) == len(per_rank_rows)
        rows = sorted(
            start
            for rank in range(world_size)
            for w in range(workers)
            for start, _ in slot_batches(3, 12, 50, rank, world_size, w, workers)
        )
        assert rows == epoch_rows, (world_size, workers)
        assert per_rank == [12 // world_size] * world_size
    with pytest.raises(ValueError, match="multiple of the world size"):
        list(slot_batches(0, 10, 50, 0, 4, 0, 1))
    with pytest.raises(ValueError):
        list(slot_batches(0, 12, 50, 2, 2, 0, 1))


def test_help_explains_the_label_convention_and_the_frame():
    assert "1 means the ray hits the object (occluded)" in rayvis.Scene.sample.__doc__
    assert "occluded" in rayvis.LABEL_CONVENTION
    for query in [rayvis.Scene.sample, rayvis.Scene.sample_rows, rayvis.Scene.occluded, rayvis.Model.logits]:
        assert "normalised frame" in query.__doc__, query.__name__


def test_a_row_count_no_memory_can_hold_is_refused_naming_the_limit():
    # Issue 23: a count reached the allocator, which refused only an array
    # larger than the kernel would promise; below that, overcommit let it
    # through and the kernel killed the process as the rows were written.
    scene = rayvis.load_scene(CUBE)
    with pytest.raises(rayvis.RayvisError, match="GiB available"):
        scene.sample_rows(0, 10**13)
