"""A PyTorch ``IterableDataset`` of fresh Algorithm-1 batches (imported only
where PyTorch is installed: ``import rayvis.torch``).

Each item is one batch ``(x, y)``: ``x`` float32 ``(batch_size, 6)`` (origin ``p``,
unit direction ``ω``), ``y`` float32 ``(batch_size,)`` labels, **1 = the ray hits
the object (occluded), 0 = it escapes**. Use it with ``batch_size=None`` in the
DataLoader (the dataset batches itself)::

    data = rayvis.torch.VisibilityDataset("scenes/bunny.toml", batch_size=4096,
                                          batches_per_epoch=100, seed=1)
    loader = torch.utils.data.DataLoader(data, batch_size=None, num_workers=2)
    for epoch in range(3):
        data.set_epoch(epoch)       # fresh rows every epoch
        for x, y in loader: ...

Rows are drawn as :mod:`rayvis._stream` describes: each DataLoader worker draws
its own batches, no two workers repeat a row, and the whole stream is a function
of ``seed`` (the same bytes for any number of workers or threads).
"""

from __future__ import annotations

from typing import Iterator, Optional, Sequence, Tuple

import torch
from torch.utils.data import IterableDataset, get_worker_info

from . import load_scene
from ._stream import worker_batches

__all__ = ["VisibilityDataset"]


class VisibilityDataset(IterableDataset):
    """Streams Algorithm-1 batches of the scene at ``path`` (see the module docs).

    ``light_pos``/``light_radius`` are :func:`rayvis.load_scene`'s overrides;
    ``backend`` labels the rays (default: the ground truth); ``threads`` is the
    thread count of each worker's sampler (default: 1 inside a DataLoader worker,
    all cores in the main process). The scene is loaded once per process, on
    first use, so the dataset pickles for any worker start method.
    """

    def __init__(
        self,
        path,
        batch_size: int = 4096,
        batches_per_epoch: int = 1000,
        seed: int = 0,
        backend: Optional[str] = None,
        threads: Optional[int] = None,
        light_pos: Optional[Sequence[float]] = None,
        light_radius: Optional[float] = None,
    ):
        super().__init__()
        if batch_size < 1 or batches_per_epoch < 1:
            raise ValueError("batch_size and batches_per_epoch must be at least 1")
        self.path = str(path)
        self.batch_size = batch_size
        self.batches_per_epoch = batches_per_epoch
        self.seed = seed
        self.backend = backend
        self.threads = threads
        self.light_pos = light_pos
        self.light_radius = light_radius
        self.epoch = 0
        self._scene = None

    def set_epoch(self, epoch: int) -> None:
        """Draw epoch ``epoch``'s rows on the next iteration (fresh data per epoch)."""
        self.epoch = epoch

    def __len__(self) -> int:
        return self.batches_per_epoch

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_scene"] = None
        return state

    def __iter__(self) -> Iterator[Tuple[torch.Tensor, torch.Tensor]]:
        info = get_worker_info()
        worker, workers = (0, 1) if info is None else (info.id, info.num_workers)
        threads = self.threads if self.threads is not None else (None if info is None else 1)
        if self._scene is None:
            self._scene = load_scene(self.path, self.light_pos, self.light_radius)
        for start, count in worker_batches(
            self.epoch, self.batches_per_epoch, self.batch_size, worker, workers
        ):
            x, y = self._scene.sample_rows(start, count, self.seed, self.backend, threads)
            yield torch.from_numpy(x), torch.from_numpy(y.astype("float32"))
