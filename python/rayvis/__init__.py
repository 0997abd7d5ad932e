"""rayvis: learned shadow-ray visibility, from Python.

Thin bindings over the Rust core (the same code as the ``rayvis`` command line):
load a scene, draw Algorithm-1 datasets as numpy arrays (the same arrays
``rayvis sample`` writes for the same arguments), answer occlusion queries in
batches on all cores, render, and evaluate trained models. ``rayvis.torch``
(imported only when PyTorch is installed) streams fresh batches to a DataLoader.

Label convention, everywhere: ``y = 1`` means the ray hits the object (occluded);
``y = 0`` means it escapes.

Errors raise :class:`RayvisError`, a ``ValueError`` whose message is the one the
command line prints after ``rayvis: error:``; it pickles, so an error in a
DataLoader or process-pool worker comes back as itself. :class:`Scene` and
:class:`Model` pickle too (by path and settings: the other process loads the
same files again).

**Frames.** Every query, dataset row and model input is in the scene's
*normalised frame*: the occluder's bounding box centred at the origin and scaled
so that ``(1 + α)·half-diagonal = 1`` (after the scene file's
``occluder.rotation_deg``, if any). The *mesh frame* is the occluder's own
coordinates (an OBJ file's, as trimesh reads them). :meth:`Scene.to_normalised`,
:meth:`Scene.from_normalised` and :attr:`Scene.matrix` map between the two;
``frame="mesh"`` makes :meth:`Scene.sample`, :meth:`Scene.sample_rows` and
:meth:`Scene.occluded` take or give mesh-frame rays.

Long calls check for signals between chunks: Ctrl-C raises ``KeyboardInterrupt``
within a fraction of a second (except :meth:`Scene.render`, which is one library
call). In a ``fork`` child (a DataLoader or ``multiprocessing`` worker on
Linux) the module runs on a thread pool of that process's own.
"""

from __future__ import annotations

import os
from typing import Optional, Sequence, Tuple

import numpy as np

from . import _rayvis
from ._rayvis import LABEL_CONVENTION, RayvisError

__all__ = [
    "FRAMES",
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


FRAMES = ("normalised", "mesh")


def _check_frame(frame: str) -> str:
    if frame not in FRAMES:
        raise RayvisError(f'frame: expected "normalised" or "mesh", got {frame!r}')
    return frame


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
    in a build without Embree) are built on first use and kept. A scene pickles
    as its path and overrides: unpickling loads the file again.
    """

    def __init__(
        self,
        native: _rayvis.Scene,
        path: str,
        light_pos: Optional[Sequence[float]] = None,
        light_radius: Optional[float] = None,
    ):
        self._native = native
        self._path = path
        self._light_pos = light_pos
        self._light_radius = light_radius

    def __reduce__(self):
        return (load_scene, (self._path, self._light_pos, self._light_radius))

    @property
    def path(self) -> str:
        """The scene file, as an absolute path."""
        return self._path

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

    @property
    def matrix(self) -> np.ndarray:
        """float64 ``(4, 4)``: the map from the mesh frame to the normalised frame,
        acting on columns ``(x, y, z, 1)``: ``s·R`` then the translation ``−s·c``
        (``R`` the scene file's ``occluder.rotation_deg``, ``c`` the centre of the
        rotated occluder's bounding box, ``s = 1 / ((1 + α)·half-diagonal)``)."""
        return np.array(self._native.matrix, dtype=np.float64)

    @property
    def vertices(self) -> np.ndarray:
        """The occluder's vertices, float32 ``(n, 3)``, in the **normalised** frame
        (the triangles every back end traces; empty for an analytic sphere)."""
        return self._native.vertices.reshape(-1, 3)

    @property
    def faces(self) -> np.ndarray:
        """The occluder's triangles, uint32 ``(m, 3)`` indices into :attr:`vertices`,
        the triangles every back end traces. For a mesh occluder without
        ``subdivisions``: the OBJ file's faces in its order (polygons
        triangulated), with the vertices numbered in their order of first use
        by the faces. With ``subdivisions`` each of those triangles is replaced,
        in the same order, by its grid of 4ⁿ smaller ones, and the new edge and
        interior points are numbered after the original vertices; procedural
        occluders (torus, lattice, zoo, ...) are numbered by their generator."""
        return self._native.faces.reshape(-1, 3)

    def to_normalised(self, points, direction: bool = False) -> np.ndarray:
        """Mesh-frame ``points`` (``(n, 3)``, converted to float32 as an OBJ file
        is read) in the normalised frame, float32 ``(n, 3)``.

        With ``direction=True`` they are vectors: only ``s·R`` applies, so that a
        ray ``p + t·d`` maps to ``p' + t·d'`` with the same ``t`` (``d'`` is not
        unit length). The OBJ file's vertices map onto :attr:`vertices` exactly
        (bit for bit; :attr:`faces` says which is which)."""
        rows = _float32_rows("points", points, 3)
        return self._native.transform(rows, True, direction).reshape(-1, 3)

    def from_normalised(self, points, direction: bool = False) -> np.ndarray:
        """Normalised-frame ``points`` (``(n, 3)``) in the mesh frame, float32
        ``(n, 3)``: the inverse of :meth:`to_normalised` (computed in float64,
        rounded once)."""
        rows = _float32_rows("points", points, 3)
        return self._native.transform(rows, False, direction).reshape(-1, 3)

    def _rows_in_frame(self, x: np.ndarray, frame: str) -> np.ndarray:
        """Dataset rows (normalised frame) in ``frame``: mesh-frame origins and
        unit mesh-frame directions."""
        if _check_frame(frame) == "normalised":
            return x
        origins = self.from_normalised(x[:, :3])
        directions = self.from_normalised(x[:, 3:], direction=True).astype(np.float64)
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        return np.ascontiguousarray(np.hstack([origins, directions.astype(np.float32)]))

    def sample(
        self,
        n: int,
        seed: int = 0,
        shard: Tuple[int, int] = (0, 1),
        backend: Optional[str] = None,
        threads: Optional[int] = None,
        frame: str = "normalised",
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

        The rows are in the **normalised frame** (the frame of ``rayvis sample``'s
        files and of :class:`Model` inputs); ``frame="mesh"`` gives mesh-frame
        origins and unit directions instead (see :meth:`to_normalised`).
        """
        x, y = self._native.sample(n, seed, tuple(shard), backend, threads)
        return self._rows_in_frame(x.reshape(-1, 6), frame), y

    def sample_rows(
        self,
        start: int,
        count: int,
        seed: int = 0,
        backend: Optional[str] = None,
        threads: Optional[int] = None,
        frame: str = "normalised",
    ) -> Tuple[np.ndarray, np.ndarray]:
        """Rows ``start .. start + count`` of the Algorithm-1 dataset for ``seed``
        (rows are functions of their index: any range can be drawn on its own).
        Same layout, label convention (1 = occluded) and ``frame`` as
        :meth:`sample` (default: the normalised frame)."""
        x, y = self._native.sample_rows(start, count, seed, backend, threads)
        return self._rows_in_frame(x.reshape(-1, 6), frame), y

    def occluded(
        self,
        origins,
        directions,
        t_max=None,
        backend: Optional[str] = None,
        threads: Optional[int] = None,
        frame: str = "normalised",
    ) -> np.ndarray:
        """Occlusion of rays ``origins[i] + t·directions[i]``, ``0 < t ≤ t_max[i]``.

        ``origins`` and ``directions`` are ``(n, 3)`` arrays (converted to
        float32); ``t_max`` is ``None`` (unbounded rays, as in datasets), a number,
        or an ``(n,)`` array. Returns bool ``(n,)``: True where the occluder blocks
        the ray (label 1). Invalid rays (NaN, infinite, zero direction) are False.
        Runs in batches on all cores (or ``threads``) with the GIL released.

        The rays are in the **normalised frame** (as :meth:`sample` gives them).
        With ``frame="mesh"`` they are in the mesh frame (an OBJ file's
        coordinates) and ``t_max`` in mesh units; they are mapped with
        :meth:`to_normalised` first, so the answers are those of the same rays
        normalised.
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
        if _check_frame(frame) == "mesh":
            origins = self.to_normalised(origins)
            directions = self.to_normalised(directions, direction=True)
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
        """Render as ``rayvis render`` does: float32 ``(H, W, 3)`` linear RGB
        (the scene's camera and lights, which the scene file places in the
        normalised frame). One library call: Ctrl-C takes effect when it returns.

        ``visibility`` answers the shadow segments: ``"embree"``, ``"bvh"``,
        ``"brute"``, or ``"neural"`` / ``"hybrid"`` / ``"exact"`` with ``model``
        (a ``.safetensors`` file; hybrid uses the network where ``|σ(z) − ½| ≥
        confidence``; exact uses it only where its calibration made no error,
        the model file's from ``rayvis calibrate`` or one made on the spot, and
        ray traces the rest, so that the image is the ground truth's). Default:
        the ground truth (Embree, or the BVH without it).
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
    path = os.path.abspath(os.fspath(path))
    return Scene(_rayvis.load_scene(path, light_pos, light_radius), path, light_pos, light_radius)


class Model:
    """A trained classifier (``rayvis train``'s ``best.safetensors``). Its inputs
    are rays in the normalised frame of the scene it was trained on (as
    :meth:`Scene.sample` gives them); it pickles as its path."""

    def __init__(self, native: _rayvis.Model, path: str):
        self._native = native
        self._path = path

    def __reduce__(self):
        return (Model.load, (self._path,))

    @classmethod
    def load(cls, path) -> "Model":
        """Load a model file; a missing or malformed file raises RayvisError."""
        path = os.path.abspath(os.fspath(path))
        return cls(_rayvis.Model.load(path), path)

    @property
    def path(self) -> str:
        """The model file, as an absolute path."""
        return self._path

    @property
    def scene(self) -> str:
        """Name of the scene the model was trained on."""
        return self._native.scene

    def logits(self, x) -> np.ndarray:
        """Logits ``z`` (float32 ``(n,)``) of rows ``x`` (``(n, 6)``: ``p`` then
        ``ω`` in the normalised frame, as :meth:`Scene.sample` gives them);
        ``z ≥ 0`` predicts occluded."""
        return self._native.logits(_float32_rows("x", x, 6))

    def probabilities(self, x) -> np.ndarray:
        """``σ(z)``: the predicted probability that each ray is occluded (label 1)."""
        return self._native.probabilities(_float32_rows("x", x, 6))

    def predict(self, x) -> np.ndarray:
        """Predicted labels, uint8 ``(n,)``: 1 (occluded) where ``z ≥ 0``, else 0 —
        comparable with ``y`` from :meth:`Scene.sample`."""
        return self._native.predict(_float32_rows("x", x, 6))
