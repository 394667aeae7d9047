"""Runs made of pieces that each fit a short run and resume on any machine.

A :class:`Staged` run keeps its work in ``work`` and, after every finished piece, writes
into ``out`` what a later run needs: ``STATE`` (a tar of the work folder's ``KEPT`` parts,
written atomically) and ``LOG`` (every run's log so far). A run given ``resume_from`` (an
earlier run's ``out``) unpacks that tar first, so it goes on on a fresh machine as on the
same one; a killed run loses at most the piece it was in. With a time budget > 0 a run stops
before a piece that its kind's last duration says would not fit (:class:`OutOfTime`).
"""

from __future__ import annotations

import io
import os
import tarfile
import time
from pathlib import Path


class OutOfTime(Exception):
  """The next piece would not fit the run's time budget."""


class Staged:
  """The state, log and time budget of a run of pieces (subclasses name ``LOG`` and ``KEPT``)."""

  STATE = "state.tar"
  LOG = "run.log"
  KEPT = ()  # what the state tar holds of the work folder

  def __init__(self, work, out, resume_from="", time_budget_s: float = 0.0, log=print):
    self.work, self.out, self.resume_from = Path(work), Path(out), str(resume_from or "")
    self.budget = float(time_budget_s)
    self.t0, self.last, self.open = time.perf_counter(), {}, None
    self.lines = []
    self._log = log
    self.out.mkdir(parents=True, exist_ok=True)
    earlier = Path(self.resume_from) / self.LOG if self.resume_from else self.out / self.LOG
    self.history = earlier.read_text() if earlier.exists() else ""

  def log(self, text):
    self._log(text)
    self.lines.append(text)
    (self.out / self.LOG).write_text(self.history + "".join(f"{ln}\n" for ln in self.lines))

  def unpack(self):
    src = Path(self.resume_from) / self.STATE if self.resume_from else None
    if src is None or not src.exists():
      return
    self.work.mkdir(parents=True, exist_ok=True)
    with tarfile.open(src) as t:
      t.extractall(self.work, filter="data")
    self.log(f"resumed from {src}")

  def pack(self):
    """The state tar of the work folder's kept parts, written atomically."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w") as t:
      for name in self.KEPT:
        if (self.work / name).exists():
          t.add(self.work / name, arcname=name)
    tmp = self.out / f"{self.STATE}.tmp"
    tmp.write_bytes(buf.getvalue())
    os.replace(tmp, self.out / self.STATE)

  def spent(self) -> float:
    return time.perf_counter() - self.t0

  def piece(self, kind, name):
    """Called before each piece: the last one is closed, the state so far written, the budget checked."""
    self.close()
    if self.budget > 0 and kind in self.last and self.spent() + self.last[kind] > self.budget:
      raise OutOfTime(
          f"stopped before {name}: {self.spent():.0f} s spent, the last such piece took "
          f"{self.last[kind]:.0f} s, budget {self.budget:.0f} s"
      )
    self.open = (kind, time.perf_counter())

  def close(self):
    """The open piece (if any) finished; the state written once either way."""
    if self.open is not None:
      self.finished()
    else:
      self.pack()

  def finished(self):
    """The open piece is done: its duration kept for the budget, the state written."""
    kind, t = self.open
    self.last[kind], self.open = time.perf_counter() - t, None
    self.pack()
