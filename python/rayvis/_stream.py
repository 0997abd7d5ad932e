"""Which rows each DataLoader worker draws (no PyTorch needed, so it is tested
without it).

The stream for one seed is the Algorithm-1 dataset's rows 0, 1, 2, ... (rows are
functions of their index). Epoch ``e`` covers rows ``[e·B·S, (e+1)·B·S)`` for
``B = batches_per_epoch`` batches of ``S = batch_size`` rows, so every epoch is
fresh data; batch ``b`` of an epoch is its rows ``[b·S, (b+1)·S)``. Worker ``w``
of ``W`` takes the batches ``b ≡ w (mod W)``: no two workers draw the same row,
and together they draw every batch of the epoch exactly once, whatever ``W``.
"""

from __future__ import annotations

from typing import Iterator, Tuple


def worker_batches(
    epoch: int, batches_per_epoch: int, batch_size: int, worker: int, workers: int
) -> Iterator[Tuple[int, int]]:
    """``(first_row, row_count)`` of each batch worker ``worker`` of ``workers``
    draws in epoch ``epoch``, in order."""
    if batches_per_epoch < 1 or batch_size < 1:
        raise ValueError("batches_per_epoch and batch_size must be at least 1")
    if not 0 <= worker < workers:
        raise ValueError(f"worker {worker} of {workers}")
    epoch_start = epoch * batches_per_epoch * batch_size
    for batch in range(worker, batches_per_epoch, workers):
        yield epoch_start + batch * batch_size, batch_size
