"""Edge datasets on disk: chunks of ``EdgeBatch`` arrays as ``.npz`` files, written atomically.

A dataset is a folder of ``chunk_00000.npz``, ``chunk_00001.npz``, ... (or a single
``.npz``). Each chunk is written to a temporary name and renamed, so an interrupted writer
leaves only complete chunks behind.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from superedge_jax.core.files import write_json
from superedge_jax.data.batch import FELL, EdgeBatch

FIELDS = EdgeBatch._fields

# what a positive label means: "failure" = the rollout failed on the edge (fell or got stuck,
# as collected: a failure point in the edge's corridor after its plan); "fall" = it fell there
# (the paper's labels, from the ``outcome`` field); "blame" = the failure of its rollout is
# blamed on this edge (``rollout.blame``; the ``blame`` field, with ``blame_weight`` so that
# each failure event counts once)
LABELS = ("failure", "fall", "blame")
# what a regression model learns (the EdgeBatch's ``cost`` when loaded): "cost" = the failure
# cost as collected (the mean sample cost in the edge's corridor); "energy" = the actuators'
# mechanical energy spent in the corridor per metre of edge, J/m; "tracking" = the mean
# speed-tracking error there, m/s (the dataset fields of those names)
TARGETS = ("cost", "energy", "tracking")
# which heights a classifier reads: "observed" = binned from the robot's point memory (the
# ``heights`` and ``counts`` fields); "true" = the terrain itself over the same cells
# (``heights_true``, privileged: every cell known, counts 1 everywhere)
HEIGHTS = ("observed", "true")


def chunk_file(folder, index: int) -> Path:
  """The file of chunk ``index`` in dataset folder ``folder`` (as ``save_chunk`` writes it)."""
  return Path(folder) / f"chunk_{int(index):05d}.npz"


def save_chunk(folder, index: int, batch: EdgeBatch, **extra) -> Path:
  folder = Path(folder)
  folder.mkdir(parents=True, exist_ok=True)
  final = chunk_file(folder, index)
  tmp = folder / f".chunk_{index:05d}.tmp.npz"
  arrays = {k: np.asarray(v) for k, v in batch._asdict().items()}
  arrays.update({k: np.asarray(v) for k, v in extra.items()})
  np.savez(tmp, **arrays)
  os.replace(tmp, final)
  return final


def _load_one(path: Path) -> dict:
  try:
    with np.load(path, allow_pickle=False) as z:
      d = {k: z[k] for k in z.files}
  except Exception as e:
    raise ValueError(f"dataset chunk {path} is unreadable or corrupt: {e}") from e
  missing = [k for k in FIELDS if k not in d]
  if missing:
    raise ValueError(f"dataset chunk {path} lacks fields {missing}")
  n = len(d["label"])
  for k in FIELDS:
    if len(d[k]) != n:
      raise ValueError(f"dataset chunk {path}: field {k!r} has {len(d[k])} rows, label has {n}")
  return d


def chunk_paths(path):
  path = Path(path)
  if not path.exists():
    raise FileNotFoundError(f"dataset {path} does not exist")
  return [path] if path.is_file() else sorted(path.glob("chunk_*.npz"))


def load_chunks(path):
  """(files, per-chunk dicts of every array, extra fields included), each chunk validated."""
  return _load_all(path)


def _load_all(path):
  files = chunk_paths(path)
  if not files:
    raise FileNotFoundError(f"dataset folder {path} holds no chunk_*.npz files")
  return files, [_load_one(f) for f in files]


def load_examples(path) -> EdgeBatch:
  """All examples of a dataset folder (or one .npz) as one EdgeBatch of NumPy arrays."""
  _, parts = _load_all(path)
  return _batch(parts)


def _batch(parts) -> EdgeBatch:
  return EdgeBatch(*[np.concatenate([p[k] for p in parts]) for k in FIELDS])


def load_labelled(
    path, label: str = "failure", target: str = "cost", heights: str = "observed"
) -> EdgeBatch:
  """``load_examples`` with the labels of ``label`` (see ``LABELS``), the regression target
  ``target`` in the ``cost`` field (see ``TARGETS``) and the heights ``heights`` (see
  ``HEIGHTS``): "fall" keeps a positive only where its rollout ended in a fall, the same
  labels a collection with ``edges.stuck_cost=0`` writes, so one dataset serves both;
  "true" puts the terrain's own heights in ``heights`` and 1 in every cell of ``counts``."""
  if label not in LABELS:
    raise ValueError(f"label {label!r} unknown; known: {LABELS}")
  if target not in TARGETS:
    raise ValueError(f"target {target!r} unknown; known: {TARGETS}")
  if heights not in HEIGHTS:
    raise ValueError(f"heights {heights!r} unknown; known: {HEIGHTS}")
  if label == "failure" and target == "cost" and heights == "observed":
    return load_examples(path)
  _, parts = _load_all(path)
  b = _batch(parts)
  need = {"outcome": "label='fall'"} if label == "fall" else {}
  if label == "blame":
    need["blame"] = (
        "label='blame' (re-collect the dataset with experiments.collect, which stores it)"
    )
  if heights == "true":
    need["heights_true"] = (
        "heights='true' (re-collect the dataset with experiments.collect, which stores "
        "the terrain's own heights of every edge)"
    )
  if target != "cost":
    need[target] = (
        f"target={target!r} (re-collect the dataset with experiments.collect, which "
        f"stores the energy and tracking fields)"
    )
  for field, why in need.items():
    if not all(field in p for p in parts):
      raise ValueError(f"dataset {path} has chunks without the {field!r} field, needed for {why}")
  if label == "fall":
    fell = np.concatenate([p["outcome"] for p in parts]) == FELL
    b = b._replace(label=(b.label * fell).astype(b.label.dtype))
  if target != "cost":
    b = b._replace(cost=np.concatenate([p[target] for p in parts]).astype(b.cost.dtype))
  if heights == "true":
    true = np.concatenate([p["heights_true"] for p in parts]).astype(b.heights.dtype)
    b = b._replace(heights=true, counts=np.ones_like(b.counts))
  if label == "blame":
    b = b._replace(label=(np.concatenate([p["blame"] for p in parts]) == 1).astype(b.label.dtype))
  return b


def example_weights(path, label: str) -> np.ndarray:
  """Per-example training weights of a label definition: ``blame_weight`` for "blame" (each
  failure event counts once), 1 for the others."""
  if label != "blame":
    return np.ones(len(load_field(path, "label")), np.float32)
  return load_field(path, "blame_weight").astype(np.float32)


def load_field(path, name: str) -> np.ndarray:
  """One per-example field of every chunk of a dataset (e.g. ``rollout``), in the order of
  :func:`load_examples`, read alone from each chunk (not the height fields beside it); a chunk
  without it is an error naming the field."""
  files = chunk_paths(path)
  if not files:
    raise FileNotFoundError(f"dataset folder {path} holds no chunk_*.npz files")
  out = []
  for f in files:
    try:
      z = np.load(f, allow_pickle=False)
    except Exception as e:
      raise ValueError(f"dataset chunk {f} is unreadable or corrupt: {e}") from e
    with z:
      if name not in z.files:
        raise ValueError(f"dataset {path} has chunks without the {name!r} field")
      out.append(z[name])
  return np.concatenate(out)


def _fractions(labels, groups):
  out = {}
  for g in np.unique(groups):
    m = groups == g
    out[str(g.item() if hasattr(g, "item") else g)] = {
        "count": int(m.sum()),
        "positive_fraction": float(labels[m].mean()),
    }
  return out


def observed_share(counts, lookahead) -> dict:
  """The share of edge cells holding at least one point (``counts`` > 0), over all examples
  (``overall``) and by look-ahead index (``by_lookahead``): how much of each edge the sensors
  saw. Each example weighs the same; empty inputs give None."""
  counts, look = np.asarray(counts), np.asarray(lookahead)
  if counts.shape[:1] != look.shape:
    raise ValueError(f"counts has {counts.shape[:1]} examples, lookahead {look.shape}")
  per = (counts.reshape(len(counts), -1) > 0).mean(axis=1) if counts.size else np.zeros(0)
  return {
      "overall": float(per.mean()) if per.size else None,
      "by_lookahead": {str(int(k)): float(per[look == k].mean()) for k in np.unique(look)},
  }


def summarize(path, outcome_names=None) -> dict:
  """Counts and positive fractions overall, by look-ahead index and, where the chunks carry
  them, by terrain family (``family``: name or index per example) and by how the example's
  rollout ended (``outcome``: a code, shown as ``outcome_names[code]`` when given). With
  fall-or-stuck labels, ``by_outcome`` tells which failure the positives come from.
  ``observed_share``: the share of edge cells the sensors saw (:func:`observed_share`)."""
  files, parts = _load_all(path)
  label = np.concatenate([p["label"] for p in parts])
  look = np.concatenate([p["lookahead"] for p in parts])
  out = {
      "chunks": len(files),
      "examples": int(label.size),
      "positive_fraction": float(label.mean()) if label.size else None,
      "by_lookahead": _fractions(label, look) if label.size else {},
      "observed_share": observed_share(np.concatenate([p["counts"] for p in parts]), look),
  }
  if all("family" in p for p in parts) and label.size:
    out["by_family"] = _fractions(label, np.concatenate([p["family"] for p in parts]))
  if all("outcome" in p for p in parts) and label.size:
    code = np.concatenate([p["outcome"] for p in parts])
    if outcome_names is not None:
      if code.min() < 0 or code.max() >= len(outcome_names):
        raise ValueError(
            f"dataset {path}: outcome codes {sorted(set(code.tolist()))} outside "
            f"0..{len(outcome_names) - 1} of {tuple(outcome_names)}"
        )
      code = np.asarray(outcome_names)[code]
    out["by_outcome"] = _fractions(label, code)
  return out


def summary_lines(s: dict) -> list:
  """A :func:`summarize` result as printed lines."""
  lines = [
      f"{s['examples']} examples in {s['chunks']} chunks, positive fraction {s['positive_fraction']}"
  ]
  for name in ("by_lookahead", "by_family", "by_outcome"):
    for k, v in s.get(name, {}).items():
      lines.append(
          f"  {name[3:]:9s} {k:>16s}: {v['count']:8d} examples, {v['positive_fraction']:.3f} positive"
      )
  return lines


def write_summary(path, outcome_names=None, log=print) -> dict:
  """:func:`summarize` of a dataset folder (or chunk), logged and written as ``summary.json``
  beside it."""
  s = summarize(path, outcome_names)
  for line in summary_lines(s):
    log(line)
  p = Path(path)
  out = (p if p.is_dir() else p.parent) / "summary.json"
  write_json(out, s)
  log(f"summary written to {out}")
  return s


def _compact(name: str, a: np.ndarray) -> np.ndarray:
  """A field in its smallest lossless-enough dtype for transport: float32 height fields as
  float16 (1 mm at 1 m), integer counts in the narrowest unsigned type that holds their
  maximum exactly; every other field unchanged."""
  if name in ("heights", "heights_true") and a.dtype == np.float32:
    return a.astype(np.float16)
  if name == "counts":
    if a.size and (np.any(a < 0) or np.any(a != np.round(a))):
      raise ValueError("export: counts must be non-negative whole numbers")
    top = float(a.max()) if a.size else 0.0
    return a.astype(np.uint8 if top < 2**8 else np.uint16 if top < 2**16 else np.uint32)
  return a


def export_compact(src, dst, max_mb: float, files: int = 1) -> dict:
  """Copies whole rollouts of dataset ``src`` (chunk by chunk, in order) into at most
  ``files`` compressed chunks of at most ``max_mb`` MB each under ``dst`` (heights as float16,
  counts as the narrowest exact integer type, see :func:`_compact`), e.g. to carry a
  GPU-collected dataset off a machine whose file transfers are limited. Every field of the
  source chunks is kept; ``rollout_outcomes`` (a per-chunk field) is dropped. Returns the
  examples and rollouts copied and those left out, so the cut is stated, never silent."""
  files_in, parts = _load_all(src)
  if int(files) < 1 or not float(max_mb) > 0:
    raise ValueError(f"export: files must be >= 1 and max_mb > 0, got {files}, {max_mb}")
  if any("rollout" not in p for p in parts):
    raise ValueError(
        f"export: dataset {src} has chunks without the 'rollout' field (whole rollouts are copied)"
    )
  n = len(parts[0]["label"])
  keys = [
      k for k, v in parts[0].items() if np.ndim(v) >= 1 and len(v) == n and k != "rollout_outcomes"
  ]
  data = {k: np.concatenate([p[k] for p in parts]) for k in keys}
  total = len(data["label"])
  per = sum(
      _compact(k, v[:1]).nbytes for k, v in data.items()
  )  # bytes per example before compression
  dst = Path(dst)
  dst.mkdir(parents=True, exist_ok=True)
  _, first = np.unique(data["rollout"], return_index=True)
  order = data["rollout"][np.sort(first)]  # rollouts in the order they appear
  start, copied, written = 0, 0, []
  for i in range(int(files)):
    if start >= len(order):
      break
    # grow the file a block of rollouts at a time, while its compressed size stays under the limit
    lo, hi = start, len(order)
    while lo < hi:  # the most rollouts from ``start`` whose raw size fits 3x the limit, then shrink
      mid = (lo + hi + 1) // 2
      if np.isin(data["rollout"], order[start:mid]).sum() * per <= 3 * max_mb * 1e6:
        lo = mid
      else:
        hi = mid - 1
    end = max(lo, start + 1)
    while True:
      m = np.isin(data["rollout"], order[start:end])
      path = chunk_file(dst, i)
      tmp = dst / f".chunk_{i:05d}.tmp.npz"
      np.savez_compressed(tmp, **{k: _compact(k, v[m]) for k, v in data.items()})
      if tmp.stat().st_size <= max_mb * 1e6 or end == start + 1:
        break
      end = start + max(1, int((end - start) * 0.9 * max_mb * 1e6 / tmp.stat().st_size))
    if tmp.stat().st_size > max_mb * 1e6:
      tmp.unlink()
      raise ValueError(f"export: one rollout of {src} is over {max_mb} MB compressed")
    os.replace(tmp, path)
    copied += int(m.sum())
    written.append(str(path))
    start = end
  rollouts = min(start, len(order))
  return {
      "source_chunks": len(files_in),
      "examples": copied,
      "examples_left_out": total - copied,
      "rollouts": rollouts,
      "rollouts_left_out": len(order) - rollouts,
      "files": written,
  }
