"""Training throughput of rayvis beside PyTorch's on the CPU, per preset: the
body of scripts/bench-training-torch (which finds the PyTorch environment and
the rayvis binary; run that).

For each preset: one dataset (``rayvis sample``: training and validation
files, made once and shared), ``rayvis train --data`` on it for ``--epochs``
epochs on ``--threads`` threads, then the parity check (the PyTorch network of
scripts/torch_network.py loaded with rayvis's ``best.safetensors`` must give
rayvis's own validation loss and accuracy for that epoch, from its
``metrics.jsonl``; with the rayvis Python package importable, also its logits
row by row), then the same network and encoding trained in PyTorch
(``torch.set_num_threads(threads)``) on the same rows, the same batch, loss,
Adam settings and schedule, the same number of epochs and steps.

What the samples/s include, on both sides: every step of an epoch over the
fixed set — the epoch's shuffle, gathering each batch's rows, the encoding
(chord, octaves, grid), the forward and backward passes and the optimiser
step. Not included: reading the files, the first epoch (warm-up: allocation,
the first-touch of the table and moments), validation after each epoch (rayvis
times it apart) and checkpoints. Samples/s = rows of epochs 2…E / their
seconds.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import subprocess
import sys
import time
from pathlib import Path

import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parent))
import torch_network  # noqa: E402

PRESETS = ["thesis", "fast", "accurate"]
# Validation loss agreement: relative, and the correct rows that may flip
# (logits within rounding of 0) per million validation rows.
LOSS_TOLERANCE = 1e-4
FLIPS_PER_MILLION = 200
# Logits (where the rayvis package imports): |Δz| ≤ this · (1 + |z|).
LOGIT_TOLERANCE = 1e-4


def run(command: list, **kwargs) -> subprocess.CompletedProcess:
    """Run ``command`` (at the benchmark's own priority); its failure stops the benchmark with its stderr."""
    done = subprocess.run([*map(str, command)], capture_output=True, text=True, **kwargs)
    if done.returncode != 0:
        sys.exit(f"bench-training-torch: {' '.join(map(str, command))} failed:\n{done.stderr}")
    return done


def make_data(args, work: Path) -> tuple:
    """The training and validation files (seeds 0 and 1), made once per work
    folder, scene and size."""
    scene = Path(args.scene).stem
    train = work / f"{scene}-train-{args.rows}.npz"
    validation = work / f"{scene}-val-{args.val_rows}.npz"
    for path, rows, seed in [(train, args.rows, 0), (validation, args.val_rows, 1)]:
        if not path.exists():
            run([args.rayvis, "sample", args.scene, "-n", rows, "-o", path, "--seed", seed,
                 "--threads", args.threads, "--no-reference", "--force"])
    return train, validation


def rayvis_training(args, preset: str, train: Path, validation: Path, work: Path) -> dict:
    """``rayvis train --data`` on the files: its samples/s over epochs 2…E,
    the run folder and its metrics."""
    run_dir = work / f"rayvis-{preset}"
    run([args.rayvis, "train", args.scene, "-o", run_dir, "--preset", preset, "--data", train,
         "--val", validation, "--epochs", args.epochs, "--threads", args.threads, "--force", "--json"])
    metrics = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines() if line]
    timed = metrics[1:] if len(metrics) > 1 else metrics
    rows = sum(m["train_rows"] for m in timed)
    seconds = sum(m["train_seconds"] for m in timed)
    return {"run_dir": run_dir, "metrics": metrics, "samples_per_s": rows / seconds}


def parity(run_dir: Path, metrics: list, validation: Path) -> dict:
    """The PyTorch network with the weights of ``best.safetensors`` against
    rayvis's validation loss and accuracy of that epoch (and its logits when
    the rayvis package imports); exits non-zero when they differ."""
    model = run_dir / "best.safetensors"
    network, metadata = torch_network.load_model(model)
    x, y = torch_network.read_npz(validation)
    recorded = metrics[int(metadata["epoch"]) - 1]
    loss, correct = torch_network.mean_loss_and_correct(network, x, y)
    confusion = recorded["val_confusion"]
    rayvis_correct = confusion["true_negative"] + confusion["true_positive"]
    report = {
        "rows": len(y),
        "rayvis_val_loss": recorded["val_loss"],
        "torch_val_loss": loss,
        "rayvis_correct": rayvis_correct,
        "torch_correct": correct,
    }
    flips_allowed = max(2, len(y) * FLIPS_PER_MILLION // 1_000_000)
    same = abs(loss - recorded["val_loss"]) <= LOSS_TOLERANCE * recorded["val_loss"]
    same = same and abs(correct - rayvis_correct) <= flips_allowed
    try:
        import rayvis  # the package, where it is installed beside torch

        expected = torch.from_numpy(rayvis.Model.load(str(model)).logits(x.numpy()))
        with torch.no_grad():
            difference = ((network(x) - expected).abs() / (1.0 + expected.abs())).max().item()
        report["max_logit_difference"] = difference
        same = same and difference <= LOGIT_TOLERANCE
    except ImportError:
        report["max_logit_difference"] = None
    if not same:
        sys.exit(f"bench-training-torch: the PyTorch network is not rayvis's ({model}): {report}")
    return report


def torch_training(args, preset_settings: dict, architecture: dict, train: Path, lazy: bool) -> dict:
    """The same network, encoding, batch, loss, Adam and schedule in PyTorch:
    samples/s over epochs 2…E (see the module docs for what is timed); the
    grid's table by lazy Adam (rayvis's algorithm) or dense Adam."""
    torch.manual_seed(0)
    x, y = torch_network.read_npz(train)
    network = torch_network.VisibilityNetwork(architecture, preset_settings["encoding"], sparse_grid=lazy)
    network.train()
    optimisers = network.optimisers(preset_settings["adam"])
    batch = preset_settings["batch"]
    steps_per_epoch = -(-len(y) // batch)
    total_steps = args.epochs * steps_per_epoch
    base = preset_settings["adam"]["learning_rate"]
    step, seconds, rows_timed = 0, 0.0, 0
    for epoch in range(1, args.epochs + 1):
        started = time.perf_counter()
        order = torch.randperm(len(y), generator=torch.Generator().manual_seed(epoch))
        for indices in order.split(batch):
            if len(indices) < 2:
                continue  # batch norm needs two rows; rayvis skips them too
            step += 1
            rate = torch_network.schedule_rate(preset_settings["schedule"], base, step, total_steps)
            for optimiser in optimisers:
                for group in optimiser.param_groups:
                    group["lr"] = rate
                optimiser.zero_grad(set_to_none=True)
            loss = F.binary_cross_entropy_with_logits(network(x[indices]), y[indices])
            loss.backward()
            for optimiser in optimisers:
                optimiser.step()
        elapsed = time.perf_counter() - started
        if epoch > 1 or args.epochs == 1:
            seconds += elapsed
            rows_timed += len(y)
        print(f"  torch epoch {epoch}: {len(y) / elapsed:,.0f} samples/s, last loss {loss.item():.4f}",
              file=sys.stderr)
    return {"samples_per_s": rows_timed / seconds, "steps": step, "final_loss": loss.item()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rayvis", required=True, help="the rayvis binary")
    parser.add_argument("--scene", default="scenes/bunny.toml")
    parser.add_argument("--preset", action="append", choices=PRESETS,
                        help="repeatable; default: every built-in preset")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--rows", type=int, default=262_144, help="training rows (one epoch)")
    parser.add_argument("--val-rows", type=int, default=65_536)
    parser.add_argument("--epochs", type=int, default=3, help="epochs; the first is warm-up")
    parser.add_argument("--grid-adam", choices=["lazy", "dense", "both"], default="both",
                        help="PyTorch's optimiser on a grid's table: SparseAdam (rayvis's "
                             "lazy Adam), dense Adam over the whole table, or both runs")
    parser.add_argument("--work", default=None, help="folder for the data and runs (default: a new temporary one, kept)")
    parser.add_argument("--json", dest="json_out", default=None, help="also write the table as JSON here")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="rayvis-bench-training-"))
    work.mkdir(parents=True, exist_ok=True)
    train, validation = make_data(args, work)
    results = []
    for preset in args.preset or PRESETS:
        print(f"{preset}: rayvis train", file=sys.stderr)
        ours = rayvis_training(args, preset, train, validation, work)
        check = parity(ours["run_dir"], ours["metrics"], validation)
        print(f"{preset}: parity {check}", file=sys.stderr)
        _, metadata = torch_network.load_model(ours["run_dir"] / "best.safetensors")
        settings, architecture = metadata["preset_settings"], metadata["architecture"]
        has_grid = settings["encoding"].get("grid") is not None
        measured = {}
        for mode in ["lazy", "dense"]:
            # Without a grid both modes are the same dense Adam: measured once.
            if args.grid_adam in (mode, "both") and (has_grid or not measured):
                label = f" ({mode} Adam on the grid)" if has_grid else ""
                print(f"{preset}: torch{label}", file=sys.stderr)
                measured[mode] = torch_training(args, settings, architecture, train, mode == "lazy")
        if not has_grid:
            measured = {"lazy": next(iter(measured.values()))}
        lazy, dense = measured.get("lazy"), measured.get("dense")
        results.append({
            "preset": preset,
            "batch": settings["batch"],
            "rayvis_samples_per_s": ours["samples_per_s"],
            "torch_samples_per_s": lazy["samples_per_s"] if lazy else None,
            "torch_dense_grid_adam_samples_per_s": dense["samples_per_s"] if dense else None,
            "ratio": ours["samples_per_s"] / lazy["samples_per_s"] if lazy else None,
            "parity": check,
        })
    print(f"{args.rows} rows × {args.epochs} epochs (first = warm-up), {args.threads} threads, "
          f"torch {torch.__version__}; PyTorch = lazy Adam on the grid as rayvis, "
          f"dense = dense Adam on the grid (PyTorch's faster form)")
    print(f"{'preset':<10} {'batch':>6} {'rayvis samples/s':>17} {'PyTorch samples/s':>18} "
          f"{'ratio':>7} {'PyTorch dense':>14}")
    number = lambda value, form: format(value, form) if value is not None else "–"  # noqa: E731
    for r in results:
        print(f"{r['preset']:<10} {r['batch']:>6} {r['rayvis_samples_per_s']:>17,.0f} "
              f"{number(r['torch_samples_per_s'], ',.0f'):>18} {number(r['ratio'], '.2f'):>7} "
              f"{number(r['torch_dense_grid_adam_samples_per_s'], ',.0f'):>14}")
    if args.json_out:
        settings = {k: v for k, v in vars(args).items() if k not in ("json_out", "preset")}
        record = {"settings": settings, "torch": torch.__version__, "results": results}
        Path(args.json_out).write_text(json.dumps(record, indent=2, default=str) + "\n")


if __name__ == "__main__":
    main()
