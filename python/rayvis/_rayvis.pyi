"""Type stubs of the native module (``python/src``); users call the wrappers in
``rayvis`` (``__init__.py``), which reshape and check arrays."""

from typing import Optional, Tuple

import numpy as np
import numpy.typing as npt

LABEL_CONVENTION: str

class RayvisError(ValueError): ...

def embree_available() -> bool: ...
def load_scene(
    path: str, light_pos: Optional[list[float]] = ..., light_radius: Optional[float] = ...
) -> Scene: ...

class Scene:
    @property
    def name(self) -> str: ...
    @property
    def triangles(self) -> int: ...
    @property
    def radii(self) -> Tuple[float, float]: ...
    @property
    def resolution(self) -> Tuple[int, int]: ...
    @property
    def matrix(self) -> list[list[float]]: ...
    @property
    def vertices(self) -> npt.NDArray[np.float32]: ...
    @property
    def faces(self) -> npt.NDArray[np.uint32]: ...
    def transform(
        self, points: npt.NDArray[np.float32], to_normalised: bool, direction: bool
    ) -> npt.NDArray[np.float32]: ...
    def sample(
        self,
        n: int,
        seed: int = ...,
        shard: Tuple[int, int] = ...,
        backend: Optional[str] = ...,
        threads: Optional[int] = ...,
    ) -> Tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8]]: ...
    def sample_rows(
        self,
        start: int,
        count: int,
        seed: int = ...,
        backend: Optional[str] = ...,
        threads: Optional[int] = ...,
    ) -> Tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8]]: ...
    def occluded(
        self,
        origins: npt.NDArray[np.float32],
        directions: npt.NDArray[np.float32],
        t_max: Optional[npt.NDArray[np.float32]] = ...,
        backend: Optional[str] = ...,
        threads: Optional[int] = ...,
    ) -> npt.NDArray[np.bool_]: ...
    def render(
        self,
        spp: int = ...,
        visibility: Optional[str] = ...,
        model: Optional[str] = ...,
        seed: int = ...,
        confidence: float = ...,
        threads: Optional[int] = ...,
    ) -> Tuple[npt.NDArray[np.float32], Tuple[int, int]]: ...

class Model:
    @staticmethod
    def load(path: str) -> Model: ...
    @property
    def scene(self) -> str: ...
    def logits(self, x: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]: ...
    def probabilities(self, x: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]: ...
    def predict(self, x: npt.NDArray[np.float32]) -> npt.NDArray[np.uint8]: ...
