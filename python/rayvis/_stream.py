"""Which rows each (rank, DataLoader worker) pair draws (no PyTorch needed, so
it is tested without it).

The stream for one seed is the Algorithm-1 dataset's rows 0, 1, 2, ... (rows are
functions of their index). Epoch ``e`` covers rows ``[e·B·S, (e+1)·B·S)`` for
``B = batches_per_epoch`` batches of ``S = batch_size`` rows, so every epoch is
fresh data; batch ``b`` of an epoch is its rows ``[b·S, (b+1)·S)``.

Rank ``r`` of ``R`` (``torch.distributed``) takes the batches ``b ≡ r (mod R)``,
``B / R`` of them (``B`` must be a multiple of ``R``, so that every rank takes
the same number of steps, as DistributedDataParallel needs); worker ``w`` of
``W`` within a rank takes every ``W``-th of its rank's batches, starting at the
``w``-th. So no two (rank, worker) pairs draw the same row, and together they
draw every batch of the epoch exactly once: the union is a function of the
seed, ``B`` and ``S`` alone, the same for 1 rank × 4 workers as for 2 × 2.
"""

from __future__ import annotations

from typing import Iterator, Tuple


def check_layout(batches_per_epoch: int, batch_size: int, world_size: int) -> None:
    """Raise ValueError unless the epoch splits evenly over ``world_size`` ranks."""
    if batches_per_epoch < 1 or batch_size < 1:
        raise ValueError("batches_per_epoch and batch_size must be at least 1")
    if world_size < 1:
        raise ValueError(f"world_size must be at least 1, got {world_size}")
    if batches_per_epoch % world_size != 0:
        raise ValueError(
            f"batches_per_epoch ({batches_per_epoch}) must be a multiple of the world size "
            f"({world_size}), so that every rank takes the same number of steps"
        )


def rank_batches(batches_per_epoch: int, world_size: int) -> int:
    """How many batches each rank draws per epoch."""
    return batches_per_epoch // world_size


def slot_batches(
    epoch: int,
    batches_per_epoch: int,
    batch_size: int,
    rank: int,
    world_size: int,
    worker: int,
    workers: int,
) -> Iterator[Tuple[int, int]]:
    """``(first_row, row_count)`` of each batch that worker ``worker`` of
    ``workers`` on rank ``rank`` of ``world_size`` draws in epoch ``epoch``, in
    order."""
    check_layout(batches_per_epoch, batch_size, world_size)
    if not 0 <= rank < world_size:
        raise ValueError(f"rank {rank} of {world_size}")
    if not 0 <= worker < workers:
        raise ValueError(f"worker {worker} of {workers}")
    epoch_start = epoch * batches_per_epoch * batch_size
    for batch in range(rank, batches_per_epoch, world_size)[worker::workers]:
        yield epoch_start + batch * batch_size, batch_size


def worker_batches(
    epoch: int, batches_per_epoch: int, batch_size: int, worker: int, workers: int
) -> Iterator[Tuple[int, int]]:
    """:func:`slot_batches` of a single process (rank 0 of 1)."""
    return slot_batches(epoch, batches_per_epoch, batch_size, 0, 1, worker, workers)
