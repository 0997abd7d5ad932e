"""A PyTorch ``IterableDataset`` of fresh Algorithm-1 batches (imported only
where PyTorch is installed: ``import rayvis.torch``).

Each item is one batch ``(x, y)``: ``x`` float32 ``(batch_size, 6)`` (origin ``p``,
unit direction ``ω``, in the scene's normalised frame unless ``frame="mesh"``),
``y`` float32 ``(batch_size,)`` labels, **1 = the ray hits the object
(occluded), 0 = it escapes**. Use it with ``batch_size=None`` in the DataLoader
(the dataset batches itself)::

    data = rayvis.torch.VisibilityDataset("scenes/bunny.toml", batch_size=4096,
                                          batches_per_epoch=100, seed=1)
    loader = torch.utils.data.DataLoader(data, batch_size=None, num_workers=2,
                                         persistent_workers=True)
    for epoch in range(3):
        data.set_epoch(epoch)       # fresh rows every epoch, in every worker
        for x, y in loader: ...

Under ``torch.distributed`` (DistributedDataParallel) each rank draws its own
share: the rank and world size come from the default process group when it is
initialised (or from ``rank=`` and ``world_size=``). Rows are drawn as
:mod:`rayvis._stream` describes: no two (rank, worker) pairs repeat a row, every
rank takes ``batches_per_epoch / world_size`` steps, and the epoch's rows are a
function of ``seed`` alone (the same bytes for any layout of ranks, workers or
threads).
"""

from __future__ import annotations

from typing import Iterator, Optional, Sequence, Tuple

import torch
import torch.distributed
from torch.utils.data import IterableDataset, get_worker_info

from . import load_scene
from ._stream import check_layout, rank_batches, slot_batches

__all__ = ["VisibilityDataset", "chord_features"]


def chord_features(x: torch.Tensor) -> torch.Tensor:
    """The ray's chord through the unit sphere ``r_min = 1`` that holds the
    normalised occluder: ``(n, 7)``, the entry point, the exit point and 1 for a
    ray that enters the sphere ahead of its origin; zeros for one that misses it
    (such a ray is never occluded). ``x`` is ``(n, 6)`` rows ``(p, ω)`` in the
    normalised frame with unit ``ω``. An easier input for a small network than
    the raw ray (the ``accurate`` preset of ``rayvis train`` encodes the chord
    too)."""
    origin, direction = x[:, :3], x[:, 3:]
    # |p + t·ω|² = 1: t² + 2bt + c = 0 with b = p·ω, c = |p|² − 1 (|ω| = 1).
    b = (origin * direction).sum(dim=1, keepdim=True)
    discriminant = b * b - ((origin * origin).sum(dim=1, keepdim=True) - 1.0)
    enters = (discriminant > 0) & (b < 0)
    root = torch.sqrt(torch.clamp(discriminant, min=0.0))
    entry = origin + (-b - root) * direction
    exit_point = origin + (-b + root) * direction
    flag = enters.to(x.dtype)
    return torch.cat([entry * flag, exit_point * flag, flag], dim=1)


class VisibilityDataset(IterableDataset):
    """Streams Algorithm-1 batches of the scene at ``path`` (see the module docs).

    ``light_pos``/``light_radius`` are :func:`rayvis.load_scene`'s overrides;
    ``backend`` labels the rays (default: the ground truth); ``threads`` is the
    thread count of each worker's sampler (default: 1 inside a DataLoader worker,
    all cores in the main process); ``frame`` is :meth:`rayvis.Scene.sample`'s.
    ``rank`` and ``world_size`` (give both or neither) override
    ``torch.distributed``'s, which are read again by :meth:`set_epoch`, ``len()``
    and every iteration (a dataset made before ``init_process_group`` picks them
    up; a spawned worker keeps the ones its main process last saw). The scene is loaded once per process, on first
    use, so the dataset pickles for any worker start method. The epoch lives in
    shared memory, so :meth:`set_epoch` reaches persistent workers.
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
        rank: Optional[int] = None,
        world_size: Optional[int] = None,
        frame: str = "normalised",
    ):
        super().__init__()
        if (rank is None) != (world_size is None):
            raise ValueError("give both rank and world_size, or neither")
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
        self.frame = frame
        self._explicit_layout = None if rank is None else (rank, world_size)
        self._layout = (0, 1)
        # One int64 in shared memory: written by set_epoch in the main process,
        # read by every worker when it starts an epoch (persistent ones too).
        self._epoch = torch.zeros((), dtype=torch.int64).share_memory_()
        self._scene = None
        self._refresh_layout()

    @property
    def epoch(self) -> int:
        """The epoch the next iteration draws."""
        return int(self._epoch.item())

    @property
    def rank(self) -> int:
        """This process's rank (0 without ``torch.distributed``)."""
        return self._refresh_layout()[0]

    @property
    def world_size(self) -> int:
        """The number of ranks (1 without ``torch.distributed``)."""
        return self._refresh_layout()[1]

    def _refresh_layout(self) -> Tuple[int, int]:
        """``(rank, world_size)``: the explicit ones, else the default process
        group's where it is initialised in this process, else the last seen (a
        spawned DataLoader worker has no process group: it keeps the main
        process's)."""
        if self._explicit_layout is not None:
            layout = self._explicit_layout
        elif torch.distributed.is_available() and torch.distributed.is_initialized():
            layout = (torch.distributed.get_rank(), torch.distributed.get_world_size())
        else:
            layout = self._layout
        check_layout(self.batches_per_epoch, self.batch_size, layout[1])
        if not 0 <= layout[0] < layout[1]:
            raise ValueError(f"rank {layout[0]} is not in 0..{layout[1] - 1}")
        self._layout = layout
        return layout

    def set_epoch(self, epoch: int) -> None:
        """Draw epoch ``epoch``'s rows on the next iteration (fresh data per
        epoch), in this process and in every DataLoader worker."""
        self._refresh_layout()
        self._epoch.fill_(int(epoch))

    def __len__(self) -> int:
        """Batches this rank draws per epoch."""
        return rank_batches(self.batches_per_epoch, self._refresh_layout()[1])

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_scene"] = None
        return state

    def __iter__(self) -> Iterator[Tuple[torch.Tensor, torch.Tensor]]:
        info = get_worker_info()
        worker, workers = (0, 1) if info is None else (info.id, info.num_workers)
        rank, world_size = self._refresh_layout()
        epoch = self.epoch
        threads = self.threads if self.threads is not None else (None if info is None else 1)
        if self._scene is None:
            self._scene = load_scene(self.path, self.light_pos, self.light_radius)
        for start, count in slot_batches(
            epoch, self.batches_per_epoch, self.batch_size, rank, world_size, worker, workers
        ):
            x, y = self._scene.sample_rows(
                start, count, self.seed, self.backend, threads, frame=self.frame
            )
            yield torch.from_numpy(x), torch.from_numpy(y.astype("float32"))
