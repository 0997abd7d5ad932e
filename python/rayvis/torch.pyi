from typing import Iterator, Optional, Sequence, Tuple

import torch
from torch.utils.data import IterableDataset

class VisibilityDataset(IterableDataset[Tuple[torch.Tensor, torch.Tensor]]):
    path: str
    batch_size: int
    batches_per_epoch: int
    seed: int
    backend: Optional[str]
    threads: Optional[int]
    frame: str
    @property
    def epoch(self) -> int: ...
    @property
    def rank(self) -> int: ...
    @property
    def world_size(self) -> int: ...
    def __init__(
        self,
        path: str,
        batch_size: int = ...,
        batches_per_epoch: int = ...,
        seed: int = ...,
        backend: Optional[str] = ...,
        threads: Optional[int] = ...,
        light_pos: Optional[Sequence[float]] = ...,
        light_radius: Optional[float] = ...,
        rank: Optional[int] = ...,
        world_size: Optional[int] = ...,
        frame: str = ...,
    ) -> None: ...
    def set_epoch(self, epoch: int) -> None: ...
    def __len__(self) -> int: ...
    def __iter__(self) -> Iterator[Tuple[torch.Tensor, torch.Tensor]]: ...

def chord_features(x: torch.Tensor) -> torch.Tensor: ...
