"""Train a small PyTorch classifier on a rayvis stream, then evaluate it against
the package's own ray tracer: the recipe to copy.

One process:

    python python/examples/train_torch.py scenes/bunny.toml

DistributedDataParallel on N processes (gloo on the CPU; the same code with the
nccl backend on GPUs):

    torchrun --nproc-per-node 2 python/examples/train_torch.py scenes/bunny.toml

Each rank draws its own share of every epoch (rayvis.torch.VisibilityDataset
reads the rank and world size from torch.distributed), each DataLoader worker
its own batches, and set_epoch gives every epoch fresh rows, in persistent
workers too. Rank 0 prints the held-out accuracy: fresh rays (another seed)
labelled by Scene.occluded, the ground-truth tracer, against the accuracy of
always answering the more common label.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader

import rayvis
import rayvis.torch


def network(hidden: int) -> torch.nn.Module:
    """An MLP on the ray's chord through the unit sphere (rayvis.torch.chord_features:
    7 inputs), one logit (≥ 0: occluded)."""
    return torch.nn.Sequential(
        torch.nn.Linear(7, hidden), torch.nn.ReLU(),
        torch.nn.Linear(hidden, hidden), torch.nn.ReLU(),
        torch.nn.Linear(hidden, 1),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene", help="scene file (.toml)")
    parser.add_argument("--epochs", type=int, default=5)
    parser.add_argument("--batches-per-epoch", type=int, default=200, help="over all ranks")
    parser.add_argument("--batch-size", type=int, default=4096)
    parser.add_argument("--workers", type=int, default=2, help="DataLoader workers per rank")
    parser.add_argument("--hidden", type=int, default=64)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--test-rays", type=int, default=200_000)
    arguments = parser.parse_args()

    # torchrun sets WORLD_SIZE (and RANK, MASTER_ADDR, ...); a plain run has one rank.
    distributed = int(os.environ.get("WORLD_SIZE", "1")) > 1
    if distributed:
        dist.init_process_group("gloo")
    rank = dist.get_rank() if distributed else 0

    data = rayvis.torch.VisibilityDataset(
        arguments.scene,
        batch_size=arguments.batch_size,
        batches_per_epoch=arguments.batches_per_epoch,
        seed=arguments.seed,
    )
    loader = DataLoader(
        data, batch_size=None, num_workers=arguments.workers,
        persistent_workers=arguments.workers > 0,
    )
    torch.manual_seed(arguments.seed)  # the same initial weights on every rank
    model = network(arguments.hidden)
    if distributed:
        model = DistributedDataParallel(model)
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-2)
    loss_function = torch.nn.BCEWithLogitsLoss()

    start = time.monotonic()
    for epoch in range(arguments.epochs):
        data.set_epoch(epoch)
        total, count = 0.0, 0
        for x, y in loader:
            loss = loss_function(model(rayvis.torch.chord_features(x)).squeeze(1), y)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total, count = total + loss.item(), count + 1
        if rank == 0:
            print(f"epoch {epoch}: loss {total / count:.4f} ({time.monotonic() - start:.1f} s)")

    if rank == 0:
        # Held-out rays from another seed, labelled by the ground-truth tracer.
        scene = rayvis.load_scene(arguments.scene)
        x, _ = scene.sample(arguments.test_rays, seed=arguments.seed + 1_000_003)
        truth = scene.occluded(x[:, :3], x[:, 3:])
        with torch.no_grad():
            logits = model(rayvis.torch.chord_features(torch.from_numpy(x))).squeeze(1)
            predicted = (logits >= 0).numpy()
        accuracy = float(np.mean(predicted == truth))
        chance = float(max(truth.mean(), 1 - truth.mean()))
        print(f"accuracy {accuracy:.4f} chance {chance:.4f} on {len(x)} held-out rays")
    if distributed:
        dist.destroy_process_group()


if __name__ == "__main__":
    main()
