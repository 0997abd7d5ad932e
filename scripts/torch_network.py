"""rayvis's visibility network written again in PyTorch, for two uses: the
training-throughput comparison of scripts/bench-training-torch, and the parity
test (python/tests/test_torch_network.py) that makes "the same network"
checkable.

Contract. :class:`VisibilityNetwork` computes what ``rayvis``'s ``Network``
computes (src/nn/network.rs) from raw rows ``(p, ω)`` ``(n, 6)``:

- the encoding's parts side by side, in rayvis's column order
  (src/nn/encoding/): the base (``raw``: the row itself; ``chord``: the two
  points where the ray's line meets the bounding sphere of radius ``r``, upper
  point first, divided by ``r``; ``spherical`` is not implemented here),
  lifted by ``L`` Fourier octaves (each value ``x`` becomes ``x, sin 2⁰πx,
  cos 2⁰πx, …``, kept together per value), then the learned grid when the
  encoding has one: ``P`` points along the chord, ``L`` levels of ``F``
  trilinearly interpolated features each, point-major, dense levels indexed
  ``x + (N+1)(y + (N+1)z)``, finer ones hashed by instant-ngp's primes into
  ``T = 2^log2_table`` entries;
- dense layers with ReLU after each hidden one, batch norm (ε = 1e-5,
  momentum 0.01, dense layers before it have no bias) when the architecture
  has it, one output logit.

Training uses the same loss (mean binary cross-entropy from logits), Adam with
the preset's β₁, β₂, ε and learning-rate schedule, dense Adam on the layers and
lazy Adam on the grid's table (``torch.optim.SparseAdam``: only the entries a
batch read are stepped, as rayvis's ``apply_touched`` does; it adds ε to √v
rather than to √v̂, which differs from rayvis only in ε's scale), or, with
``sparse_grid=False``, dense Adam over the whole table (not rayvis's algorithm:
untouched entries' moments decay and they keep moving; PyTorch's faster form).

Files: :func:`load_model` reads a rayvis model file (safetensors, tensor names
of src/nn/file.rs) without the ``safetensors`` package; :func:`read_npz` reads
a ``rayvis sample`` file without numpy. Neither package is in
scripts/torch-env's environment.
"""

from __future__ import annotations

import json
import math
import struct
import zipfile
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import torch
import torch.nn.functional as F
from torch import nn

# instant-ngp's spatial-hash primes (src/nn/encoding/grid/mod.rs).
PRIMES = (1, 2_654_435_761, 805_459_861)
BATCH_NORM_EPSILON = 1e-5
BATCH_NORM_MOMENTUM = 0.01


def chord_points(raw: torch.Tensor, radius: float) -> Tuple[torch.Tensor, torch.Tensor]:
    """The two chord points of each raw row in canonical order (larger z, then
    y, then x first), in unit-sphere coordinates: src/nn/encoding/chord.rs."""
    p, omega = raw[:, :3], raw[:, 3:]
    # u = ω/|ω|, s = p·u, c = p − s·u: the line's point nearest the centre.
    u = omega / omega.norm(dim=1, keepdim=True)
    s = (p * u).sum(dim=1, keepdim=True)
    c = p - s * u
    gap = radius * radius - (c * c).sum(dim=1, keepdim=True)
    crosses = gap > 0
    half = torch.sqrt(torch.clamp(gap, min=0.0))
    # A line that misses gets its nearest sphere point for both ends.
    nearest = c * (radius / c.norm(dim=1, keepdim=True))
    entry = torch.where(crosses, c - half * u, nearest)
    exit_point = torch.where(crosses, c + half * u, nearest)
    # Lexicographic (z, y, x) comparison: does the exit come first?
    ez, ey, ex = exit_point[:, 2], exit_point[:, 1], exit_point[:, 0]
    nz, ny, nx = entry[:, 2], entry[:, 1], entry[:, 0]
    exit_first = (ez > nz) | ((ez == nz) & ((ey > ny) | ((ey == ny) & (ex > nx))))
    exit_first = exit_first.unsqueeze(1)
    scale = 1.0 / radius
    first = torch.where(exit_first, exit_point, entry) * scale
    second = torch.where(exit_first, entry, exit_point) * scale
    return first, second


def fourier(values: torch.Tensor, octaves: int) -> torch.Tensor:
    """``(n, d)`` → ``(n, d·(1 + 2L))``: each value followed by its octaves'
    sines and cosines (src/nn/encoding/fourier.rs)."""
    if octaves == 0:
        return values
    frequencies = math.pi * torch.pow(2.0, torch.arange(octaves, dtype=values.dtype))
    angles = values.unsqueeze(2) * frequencies
    # Per value: x, then (sin, cos) per octave.
    pairs = torch.stack([torch.sin(angles), torch.cos(angles)], dim=3).flatten(2)
    return torch.cat([values.unsqueeze(2), pairs], dim=2).flatten(1)


class GridLayout:
    """A grid's levels as rayvis lays them out (``GridSpec::level_layout``):
    per level its resolution ``N``, entries, first entry in the concatenated
    table, and whether it is hashed."""

    def __init__(self, spec: dict):
        self.spec = spec
        table = 1 << spec["log2_table"]
        self.levels: List[Tuple[int, int, int, bool]] = []
        offset = 0
        for level in range(spec["levels"]):
            # N_l = ⌊N₀ bˡ⌋ in double precision, as rayvis computes it.
            scale = float(struct.unpack("f", struct.pack("f", spec["growth"]))[0]) ** level
            resolution = max(1, math.floor(spec["base_resolution"] * scale))
            vertices = (resolution + 1) ** 3
            hashed = vertices > table
            entries = table if hashed else vertices
            self.levels.append((resolution, entries, offset, hashed))
            offset += entries
        self.entries = offset
        points = spec["points"]
        self.parameters = [0.5] if points == 1 else [k / (points - 1) for k in range(points)]


def grid_indices(layout: GridLayout, points: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
    """Table rows and trilinear weights of every point at every level:
    ``(m, L, 8)`` each for ``m`` points ``(m, 3)`` in unit coordinates, corner
    ``c = x + 2y + 4z`` above the cell's lowest vertex."""
    resolution = torch.tensor([level[0] for level in layout.levels])
    entries = torch.tensor([level[1] for level in layout.levels])
    offsets = torch.tensor([level[2] for level in layout.levels])
    hashed = torch.tensor([level[3] for level in layout.levels]).view(1, -1, 1)
    # [−1, 1] → [0, N] per level (m, L, 3), the cell index stopping at N − 1.
    n = resolution.to(points.dtype).view(1, -1, 1)
    g = torch.clamp((points.unsqueeze(1) + 1.0) * (0.5 * n), min=torch.zeros_like(n), max=n)
    cell = torch.minimum(g.to(torch.int64), resolution.view(1, -1, 1) - 1)
    fraction = g - cell.to(g.dtype)
    # Each axis's two vertex coordinates (m, L, 3, 2) and their index terms:
    # hashed, coordinate × prime (XORed); dense, x + (N+1)y + (N+1)²z (added).
    coordinates = cell.unsqueeze(3) + torch.tensor([0, 1])
    side = (resolution + 1).view(1, -1, 1, 1)
    dense_factors = torch.cat([torch.ones_like(side), side, side * side], dim=2)
    primes = torch.tensor(PRIMES).view(1, 1, 3, 1)
    terms = coordinates * torch.where(hashed.unsqueeze(3), primes, dense_factors)
    tx, ty, tz = terms[:, :, 0], terms[:, :, 1], terms[:, :, 2]
    # Corner c = x + 2y + 4z: z outermost, x innermost.
    xor = tz[..., :, None, None] ^ ty[..., None, :, None] ^ tx[..., None, None, :]
    total = tz[..., :, None, None] + ty[..., None, :, None] + tx[..., None, None, :]
    rows, levels = points.shape[0], len(layout.levels)
    xor, total = xor.reshape(rows, levels, 8), total.reshape(rows, levels, 8)
    # u32 products wrap mod 2³², and T divides 2³²: masking the int64 XOR gives
    # the same low bits as rayvis's u32 hash.
    index = torch.where(hashed, xor & (entries.view(1, -1, 1) - 1), total) + offsets.view(1, -1, 1)
    # Weight: f on the far side of each axis, 1 − f on the near; x·y·z in that order.
    axis = torch.stack([1.0 - fraction, fraction], dim=3)  # (m, L, 3, 2)
    wx, wy, wz = axis[:, :, 0], axis[:, :, 1], axis[:, :, 2]
    weights = (wx[..., None, None, :] * wy[..., None, :, None]) * wz[..., :, None, None]
    return index, weights.reshape(rows, levels, 8)


class VisibilityNetwork(nn.Module):
    """rayvis's network for one architecture and encoding record (the JSON
    model files store): see the module docs."""

    def __init__(self, architecture: dict, encoding: dict, sparse_grid: bool = True):
        super().__init__()
        self.architecture, self.encoding = architecture, encoding
        base = encoding["base"]
        if base not in ("raw", "chord"):
            raise ValueError(f"encoding base {base!r} is not implemented in PyTorch here")
        self.radius = float(encoding.get("sphere_radius", 1.0))
        self.octaves = int(encoding.get("fourier_octaves", 0))
        self.sparse_grid = sparse_grid
        grid = encoding.get("grid")
        self.grid = GridLayout(grid) if grid else None
        if self.grid is not None:
            features = grid["features"]
            # The concatenated table of every level, uniform in ±10⁻⁴.
            self.table = nn.Parameter(torch.empty(self.grid.entries, features).uniform_(-1e-4, 1e-4))
        width = 6 * (1 + 2 * self.octaves)
        if self.grid is not None:
            width += grid["points"] * grid["levels"] * grid["features"]
        if width != architecture["input"]:
            raise ValueError(f"encoding width {width} ≠ architecture input {architecture['input']}")
        self.linears = nn.ModuleList()
        self.norms = nn.ModuleList()
        widths = [architecture["input"], *architecture["hidden"], 1]
        batch_norm = architecture["batch_norm"]
        for index, (inputs, outputs) in enumerate(zip(widths, widths[1:])):
            hidden = index < len(widths) - 2
            linear = nn.Linear(inputs, outputs, bias=not (hidden and batch_norm))
            # He-normal weights N(0, 2/in), zero biases (src/nn/network.rs).
            nn.init.normal_(linear.weight, 0.0, math.sqrt(2.0 / inputs))
            if linear.bias is not None:
                nn.init.zeros_(linear.bias)
            self.linears.append(linear)
            if hidden and batch_norm:
                self.norms.append(
                    nn.BatchNorm1d(outputs, eps=BATCH_NORM_EPSILON, momentum=BATCH_NORM_MOMENTUM)
                )

    def encode(self, raw: torch.Tensor) -> torch.Tensor:
        """The encoded rows ``(n, input)``."""
        # The grid samples the chord whatever the base is.
        chord = self.encoding["base"] == "chord" or self.grid is not None
        first, second = chord_points(raw, self.radius) if chord else (None, None)
        base = torch.cat([first, second], dim=1) if self.encoding["base"] == "chord" else raw
        parts = [fourier(base, self.octaves)]
        if self.grid is not None:
            parts.append(self.grid_features(first, second))
        return torch.cat(parts, dim=1) if len(parts) > 1 else parts[0]

    def grid_features(self, first: torch.Tensor, second: torch.Tensor) -> torch.Tensor:
        """``(n, P·L·F)``: each point's levels' interpolated features, point-major."""
        assert self.grid is not None
        rows = first.shape[0]
        # x_k = a + t_k (b − a), then every point's corner rows and weights.
        t = torch.tensor(self.grid.parameters, dtype=first.dtype).view(1, -1, 1)
        points = (first.unsqueeze(1) + t * (second - first).unsqueeze(1)).reshape(-1, 3)
        with torch.no_grad():
            indices, weights = grid_indices(self.grid, points)
        # Σ_c w_c · table[row_c]: one gather for every point, level and corner.
        # A sparse gradient for lazy Adam (embedding); otherwise index_select,
        # whose backward (index_add) is the faster dense one on the CPU.
        if self.sparse_grid and self.training:
            gathered = F.embedding(indices, self.table, sparse=True)
        else:
            gathered = self.table.index_select(0, indices.reshape(-1))
            gathered = gathered.view(*indices.shape, self.table.shape[1])
        features = (gathered * weights.unsqueeze(3)).sum(dim=2)  # (n·P, L, F)
        return features.reshape(rows, -1)

    def forward(self, raw: torch.Tensor) -> torch.Tensor:
        """Logits ``(n,)``."""
        activation = self.encode(raw)
        last = len(self.linears) - 1
        for index, linear in enumerate(self.linears):
            activation = linear(activation)
            if index < last:
                if self.norms:
                    activation = self.norms[index](activation)
                activation = torch.relu(activation)
        return activation.squeeze(1)

    def optimisers(self, adam: dict) -> List[torch.optim.Optimizer]:
        """Adam (the preset's settings) on the layers, lazy Adam on the table."""
        betas = (adam["beta1"], adam["beta2"])
        dense = [p for name, p in self.named_parameters() if name != "table"]
        if self.grid is not None and not self.sparse_grid:
            dense.append(self.table)
        found = [torch.optim.Adam(dense, lr=adam["learning_rate"], betas=betas, eps=adam["epsilon"])]
        if self.grid is not None and self.sparse_grid:
            found.append(
                torch.optim.SparseAdam(
                    [self.table], lr=adam["learning_rate"], betas=betas, eps=adam["epsilon"]
                )
            )
        return found


def schedule_rate(schedule: dict, base: float, step: int, total: int) -> float:
    """rayvis's ``Schedule::rate``: the learning rate of step ``step`` (1-based)."""
    if schedule["kind"] == "constant":
        return base
    progress = min((max(step - 1, 0)) / max(total, 1), 1.0)
    cosine = 0.5 * (1.0 + math.cos(math.pi * progress))
    fraction = schedule["final_fraction"]
    return base * (fraction + (1.0 - fraction) * cosine)


def read_safetensors(path: Path) -> Tuple[Dict[str, torch.Tensor], Dict[str, str]]:
    """The f32 tensors and the metadata of a safetensors file."""
    data = Path(path).read_bytes()
    (length,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8 : 8 + length])
    metadata = header.pop("__metadata__", {})
    body = data[8 + length :]
    tensors = {}
    for name, entry in header.items():
        if entry["dtype"] != "F32":
            raise ValueError(f"{path}: tensor {name} is {entry['dtype']}, expected F32")
        start, end = entry["data_offsets"]
        flat = torch.frombuffer(bytearray(body[start:end]), dtype=torch.float32)
        tensors[name] = flat.reshape(entry["shape"])
    return tensors, metadata


def load_model(path: Path) -> Tuple[VisibilityNetwork, dict]:
    """The network of a rayvis model file in inference mode, and its metadata
    (``architecture``, ``encoding`` and ``preset_settings`` parsed)."""
    tensors, metadata = read_safetensors(path)
    parsed = dict(metadata)
    for key in ("architecture", "encoding", "preset_settings"):
        if key in parsed:
            parsed[key] = json.loads(parsed[key])
    if isinstance(parsed["encoding"], str):
        parsed["encoding"] = {"base": parsed["encoding"]}  # version-1 files
    network = VisibilityNetwork(parsed["architecture"], parsed["encoding"])
    with torch.no_grad():
        norms = iter(network.norms)
        for index, linear in enumerate(network.linears):
            linear.weight.copy_(tensors[f"layers.{index}.weight"])
            if linear.bias is not None:
                linear.bias.copy_(tensors[f"layers.{index}.bias"])
            else:
                norm = next(norms)
                norm.weight.copy_(tensors[f"layers.{index}.bn.weight"])
                norm.bias.copy_(tensors[f"layers.{index}.bn.bias"])
                norm.running_mean.copy_(tensors[f"layers.{index}.bn.running_mean"])
                norm.running_var.copy_(tensors[f"layers.{index}.bn.running_var"])
        if network.grid is not None:
            levels = [tensors[f"encoding.grid.levels.{l}"] for l in range(len(network.grid.levels))]
            network.table.copy_(torch.cat(levels))
    network.eval()
    return network, parsed


def read_npz(path: Path) -> Tuple[torch.Tensor, torch.Tensor]:
    """``x`` float32 ``(n, 6)`` and ``y`` float32 ``(n,)`` of a ``rayvis sample`` file."""
    arrays = {}
    with zipfile.ZipFile(path) as archive:
        for name in ("x.npy", "y.npy"):
            data = archive.read(name)
            # .npy: magic, version, little-endian header length, a dict literal.
            major = data[6]
            size_bytes = 2 if major == 1 else 4
            (length,) = struct.unpack("<H" if size_bytes == 2 else "<I", data[8 : 8 + size_bytes])
            start = 8 + size_bytes
            header = data[start : start + length].decode("latin1")
            descr = header.split("'descr':")[1].split("'")[1]
            dtype = {"<f4": torch.float32, "|u1": torch.uint8}[descr]
            flat = torch.frombuffer(bytearray(data[start + length :]), dtype=dtype)
            arrays[name] = flat
    x = arrays["x.npy"].reshape(-1, 6)
    y = arrays["y.npy"].to(torch.float32)
    if x.shape[0] != y.shape[0]:
        raise ValueError(f"{path}: {x.shape[0]} rows of x but {y.shape[0]} labels")
    return x, y


def mean_loss_and_correct(network: VisibilityNetwork, x: torch.Tensor, y: torch.Tensor) -> Tuple[float, int]:
    """Mean binary cross-entropy (accumulated in double precision) and the rows
    classified right (``z > 0`` ⇔ occluded), as rayvis's validation counts them."""
    with torch.no_grad():
        logits = torch.cat([network(chunk) for chunk in x.split(4096)])
    losses = F.binary_cross_entropy_with_logits(logits, y, reduction="none")
    correct = int(((logits > 0) == (y > 0.5)).sum())
    return float(losses.double().mean()), correct
