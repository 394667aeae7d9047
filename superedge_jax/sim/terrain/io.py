"""Loading user heightmaps (.npy, 16-bit .png) into HeightFields, and saving them."""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Tuple

import numpy as np

from superedge_jax.sim.terrain.heightfield import HeightField, make_heightfield


def _check(data: np.ndarray, path) -> np.ndarray:
  if data.ndim != 2:
    raise ValueError(f"heightmap {path} must be 2-D (rows, cols), got shape {data.shape}")
  if min(data.shape) < 2:
    raise ValueError(f"heightmap {path} needs at least 2 x 2 samples, got shape {data.shape}")
  bad = ~np.isfinite(data)
  if bad.any():
    r, c = np.argwhere(bad)[0]
    raise ValueError(
        f"heightmap {path} has {int(bad.sum())} non-finite values (first at row {r}, col {c})"
    )
  return data


def load_heightmap(path, cell: float, z_range: Optional[Tuple[float, float]] = None) -> HeightField:
  """Reads a heightmap centred on the origin with grid spacing ``cell`` metres.

  ``.npy``: heights in metres (``z_range`` must be None). ``.png``: 8- or 16-bit grey,
  mapped linearly from [0, max code] onto ``z_range`` = (z_min, z_max) metres.
  """
  path = Path(path)
  if not path.exists():
    raise FileNotFoundError(f"heightmap file {path} does not exist")
  suffix = path.suffix.lower()
  if suffix == ".npy":
    if z_range is not None:
      raise ValueError(f"z_range applies to PNG heightmaps only; {path} is .npy (metres)")
    data = np.load(path, allow_pickle=False).astype(np.float64)
  elif suffix == ".png":
    if z_range is None or len(z_range) != 2 or not z_range[1] > z_range[0]:
      raise ValueError(
          f"a PNG heightmap needs z_range=(z_min, z_max) with z_max > z_min, got {z_range}"
      )
    from PIL import Image

    with Image.open(path) as img:
      arr = np.asarray(img)
      mode = img.mode
    if arr.ndim != 2:
      raise ValueError(
          f"heightmap {path} must be a single-channel grey image, got mode {mode} shape {arr.shape}"
      )
    top = 65535.0 if arr.dtype == np.uint16 or mode.startswith("I") else 255.0
    data = z_range[0] + (arr.astype(np.float64) / top) * (z_range[1] - z_range[0])
  else:
    raise ValueError(f"unsupported heightmap format {suffix!r} for {path}; use .npy or .png")
  data = _check(data, path)
  rows, cols = data.shape
  size = ((cols - 1) * cell / 2.0, (rows - 1) * cell / 2.0)
  return make_heightfield(data, size, cell)


def save_heightmap_png(hf: HeightField, path, z_range: Tuple[float, float]) -> None:
  """Writes a 16-bit PNG; heights outside ``z_range`` raise instead of being clipped."""
  from PIL import Image

  data = np.asarray(hf.data, np.float64)
  lo, hi = z_range
  if data.min() < lo or data.max() > hi:
    raise ValueError(
        f"heights span [{data.min():.4f}, {data.max():.4f}] m, outside z_range={z_range}"
    )
  codes = np.round((data - lo) / (hi - lo) * 65535.0).astype(np.uint16)
  Image.fromarray(codes).save(path)
