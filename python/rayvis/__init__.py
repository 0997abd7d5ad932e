"""rayvis: learned shadow-ray visibility, from Python.

Thin bindings over the Rust core (the same code as the ``rayvis`` command line):
load a scene, draw Algorithm-1 datasets as numpy arrays (the same arrays
``rayvis sample`` writes for the same arguments), answer occlusion queries in
batches on all cores, render, and evaluate trained models. ``rayvis.torch``
(imported only when PyTorch is installed) streams fresh batches to a DataLoader.

Label convention, everywhere: ``y = 1`` means the ray hits the object (occluded);
``y = 0`` means it escapes.

Errors raise :class:`RayvisError`, a ``ValueError`` whose message is the one the
command line prints after ``rayvis: error:``.
"""

from __future__ import annotations

from typing import Optional, Sequence, Tuple

import numpy as np

from . import _rayvis
from ._rayvis import LABEL_CONVENTION, RayvisError

__all__ = [
    "LABEL_CONVENTION",
    "Model",
    "RayvisError",
    "Scene",
    "embree_available",
    "load_scene",
]


def embree_available() -> bool:
    """Whether this build has Intel Embree (else every query runs on the BVH,
    which is then the default back end)."""
    return _rayvis.embree_available()


def _float32_rows(name: str, array, width: int) -> np.ndarray:
    """``array`` as a C-contiguous float32 ``(n, width)`` array, or RayvisError."""
    try:
        rows = np.ascontiguousarray(array, dtype=np.float32)
    except (TypeError, ValueError) as error:
        raise RayvisError(f"{name}: not an array of numbers ({error})") from None
    if rows.ndim != 2 or rows.shape[1] != width:
        raise RayvisError(f"{name} must have shape (n, {width}), got {rows.shape}")
    return rows


class Scene:
    """A validated, normalised scene (see :func:`load_scene`).

    Back ends (``"embree"``, ``"bvh"``, ``"brute"``; ``None`` = Embree, or the BVH
    in a build without Embree) are built on first use and kept.
    """

    def __init__(self, native: _rayvis.Scene):
        self._native = native

    @property
    def name(self) -> str:
        """Scene name (the file stem)."""
        return self._native.name

    @property
    def triangles(self) -> int:
        """Number of occluder triangles."""
        return self._native.triangles

    @property
    def radii(self) -> Tuple[float, float]:
        """``(r_min, r_max)`` of Algorithm 1 (1 and 7 for the thesis's scenes)."""
        return self._native.radii

    @property
    def resolution(self) -> Tuple[int, int]:
        """Camera image size ``(width, height)``."""
        return self._native.resolution

    def sample(
        self,
        n: int,
        seed: int = 0,
        shard: Tuple[int, int] = (0, 1),
        backend: Optional[str] = None,
        threads: Optional[int] = None,
    ) -> Tuple[np.ndarray, np.ndarray]:
        """Algorithm-1 visibility samples: ``(x, y)``.

        ``x`` is float32 ``(m, 6)``: a ray's origin ``p`` then its unit direction
        ``ω``; ``y`` is uint8 ``(m,)``, the label:

        **1 means the ray hits the object (occluded), 0 means it escapes.**

        The rows are shard ``shard = (I,
        K)`` of the ``n``-row dataset for ``seed`` (``m ≈ n / K``): the same arrays,
        byte for byte, as ``rayvis sample SCENE -n n --seed seed --shard I/K`` writes
        to its ``.npz``, on any number of ``threads`` (default: all cores).
        ``backend`` labels the rays (default Embree, the ground truth; the BVH
        without Embree).
        """
        x, y = self._native.sample(n, seed, tuple(shard), backend, threads)
        return x.reshape(-1, 6), y

    def sample_rows(
        self,
        start: int,
        count: int,
        seed: int = 0,
        backend: Optional[str] = None,
        threads: Optional[int] = None,
    ) -> Tuple[np.ndarray, np.ndarray]:
        """Rows ``start .. start + count`` of the Algorithm-1 dataset for ``seed``
        (rows are functions of their index: any range can be drawn on its own).
        Same layout and label convention as :meth:`sample` (1 = occluded)."""
        x, y = self._native.sample_rows(start, count, seed, backend, threads)
        return x.reshape(-1, 6), y

    def occluded(
        self,
        origins,
        directions,
        t_max=None,
        backend: Optional[str] = None,
        threads: Optional[int] = None,
    ) -> np.ndarray:
        """Occlusion of rays ``origins[i] + t·directions[i]``, ``0 < t ≤ t_max[i]``.

        ``origins`` and ``directions`` are ``(n, 3)`` arrays (converted to
        float32); ``t_max`` is ``None`` (unbounded rays, as in datasets), a number,
        or an ``(n,)`` array. Returns bool ``(n,)``: True where the occluder blocks
        the ray (label 1). Invalid rays (NaN, infinite, zero direction) are False.
        Runs in batches on all cores (or ``threads``) with the GIL released.
        """
        origins = _float32_rows("origins", origins, 3)
        directions = _float32_rows("directions", directions, 3)
        if origins.shape != directions.shape:
            raise RayvisError(
                f"origins and directions must have the same shape, got {origins.shape} and {directions.shape}"
            )
        if t_max is not None:
            try:
                t_max = np.asarray(t_max, dtype=np.float32)
            except (TypeError, ValueError) as error:
                raise RayvisError(f"t_max: not a number or an array of numbers ({error})") from None
            if t_max.ndim == 0:
                t_max = np.full(origins.shape[0], t_max, dtype=np.float32)
            t_max = np.ascontiguousarray(t_max)
            if t_max.shape != (origins.shape[0],):
                raise RayvisError(
                    f"t_max must be a number or have shape ({origins.shape[0]},), got {t_max.shape}"
                )
        return self._native.occluded(origins, directions, t_max, backend, threads)

    def render(
        self,
        spp: int = 4,
        visibility: Optional[str] = None,
        model: Optional[str] = None,
        seed: int = 0,
        confidence: float = 0.1,
        threads: Optional[int] = None,
    ) -> np.ndarray:
        """Render as ``rayvis render`` does: float32 ``(H, W, 3)`` linear RGB.

        ``visibility`` answers the shadow segments: ``"embree"``, ``"bvh"``,
        ``"brute"``, or ``"neural"`` / ``"hybrid"`` with ``model`` (a
        ``.safetensors`` file; hybrid uses the network where ``|σ(z) − ½| ≥
        confidence``). Default: the ground truth (Embree, or the BVH without it).
        """
        rgb, (height, width) = self._native.render(
            spp, visibility, None if model is None else str(model), seed, confidence, threads
        )
        return rgb.reshape(height, width, 3)

    def __repr__(self) -> str:
        return f"rayvis.Scene({self.name!r}, {self.triangles} triangles)"


def load_scene(
    path,
    light_pos: Optional[Sequence[float]] = None,
    light_radius: Optional[float] = None,
) -> Scene:
    """Load a scene file (``.toml``), as every ``rayvis`` command does.

    ``light_pos`` moves the (first) light, ``light_radius`` makes it a point light
    (0) or a sphere light of equal power (> 0): the command line's ``--light-pos``
    and ``--light-radius``. A bad file raises :class:`RayvisError` naming the
    file, line or field.
    """
    if light_pos is not None:
        light_pos = [float(c) for c in light_pos]
        if len(light_pos) != 3:
            raise RayvisError(f"light_pos: expected 3 numbers, got {len(light_pos)}")
    return Scene(_rayvis.load_scene(str(path), light_pos, light_radius))


class Model:
    """A trained classifier (``rayvis train``'s ``best.safetensors``)."""

    def __init__(self, native: _rayvis.Model):
        self._native = native

    @classmethod
    def load(cls, path) -> "Model":
        """Load a model file; a missing or malformed file raises RayvisError."""
        return cls(_rayvis.Model.load(str(path)))

    @property
    def scene(self) -> str:
        """Name of the scene the model was trained on."""
        return self._native.scene

    def logits(self, x) -> np.ndarray:
        """Logits ``z`` (float32 ``(n,)``) of rows ``x`` (``(n, 6)``: ``p`` then
        ``ω``, as :meth:`Scene.sample` gives them); ``z ≥ 0`` predicts occluded."""
        return self._native.logits(_float32_rows("x", x, 6))

    def probabilities(self, x) -> np.ndarray:
        """``σ(z)``: the predicted probability that each ray is occluded (label 1)."""
        return self._native.probabilities(_float32_rows("x", x, 6))

    def predict(self, x) -> np.ndarray:
        """Predicted labels, uint8 ``(n,)``: 1 (occluded) where ``z ≥ 0``, else 0 —
        comparable with ``y`` from :meth:`Scene.sample`."""
        return self._native.predict(_float32_rows("x", x, 6))
