"""One rank of test_torch.py's torch.distributed run (gloo backend, file
rendezvous, so no port is chosen): draws two epochs of VisibilityDataset batches
through a DataLoader with 2 workers, takes a DistributedDataParallel step on
each, and saves the rows it drew, its step count and its final parameters.

Usage: python ddp_rank.py SCENE RENDEZVOUS_FILE RANK WORLD_SIZE OUT.npz
"""

import sys

import numpy as np
import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader

import rayvis.torch as rt


def main(scene: str, rendezvous: str, rank: int, world_size: int, out: str) -> None:
    dist.init_process_group("gloo", init_method=f"file://{rendezvous}", rank=rank, world_size=world_size)
    # Rank and world size come from the process group, as in user code.
    data = rt.VisibilityDataset(scene, batch_size=256, batches_per_epoch=8, seed=11)
    loader = DataLoader(data, batch_size=None, num_workers=2)
    torch.manual_seed(0)
    network = torch.nn.Sequential(torch.nn.Linear(6, 16), torch.nn.ReLU(), torch.nn.Linear(16, 1))
    model = DistributedDataParallel(network)
    optimiser = torch.optim.SGD(model.parameters(), lr=0.1)
    loss_function = torch.nn.BCEWithLogitsLoss()
    rows, steps = [], 0
    for epoch in range(2):
        data.set_epoch(epoch)
        for x, y in loader:
            rows.append(x.numpy())
            loss = loss_function(model(x).squeeze(1), y)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            steps += 1
    parameters = torch.cat([p.detach().flatten() for p in model.parameters()]).numpy()
    np.savez(out, rows=np.concatenate(rows), steps=steps, parameters=parameters)
    dist.destroy_process_group()


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5])
