"""Classifier training data-parallel over 2 (fake CPU) devices gives the parameters of a
1-device run for the same seed (the training rows split over the devices), and a batch size
that does not split is refused."""

import pytest
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

SCRIPT = r"""
import json, jax, numpy as np
from superedge_jax.data import synthetic
from superedge_jax.classifier import train
assert len(jax.local_devices()) == 2, jax.local_devices()
data = synthetic.make_synthetic(jax.random.key(0), 96, grid=8, max_lookahead=3)
out = {}
for d in (1, 2):
  r = train.fit(train.TrainConfig(model="cnn", epochs=3, patience=3, batch_size=16, devices=d), data)
  out[d] = [np.asarray(x).ravel().tolist() for x in jax.tree.leaves(r.params)]
  out[f"loss{d}"] = [h["val_loss"] for h in r.history]
diff = max(float(np.max(np.abs(np.array(a) - np.array(b)))) for a, b in zip(out[1], out[2]))
try:
  train.fit(train.TrainConfig(model="cnn", epochs=1, batch_size=15, devices=2), data)
  err = ""
except ValueError as e:
  err = str(e)
(rows,) = train.shard_rows(train.batch_sharding(16, 2), jax.numpy.arange(77.0))  # odd: one padding row
held = sorted(sh.data.shape[0] for sh in rows.addressable_shards)
pad_ok = bool(np.all(np.asarray(rows)[:77] == np.arange(77.0)))
print(json.dumps({"diff": diff, "loss1": out["loss1"], "loss2": out["loss2"], "err": err, "held": held,
                  "pad_ok": pad_ok}))
"""


@pytest.mark.slow
def test_two_device_classifier_training_matches_one_device():
  env = dict(os.environ, JAX_PLATFORMS="cpu")
  env["XLA_FLAGS"] = (
      env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
  ).strip()
  r = subprocess.run(
      [sys.executable, "-c", SCRIPT], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600
  )
  assert r.returncode == 0, r.stderr[-3000:]
  res = json.loads(r.stdout.strip().splitlines()[-1])
  assert res["diff"] < 1e-4, res
  assert max(abs(a - b) for a, b in zip(res["loss1"], res["loss2"])) < 1e-4, res
  assert "batch_size=15" in res["err"] and "2 devices" in res["err"], res["err"]
  assert res["held"] == [39, 39] and res["pad_ok"], res  # the data are split by rows, not copied


def test_distributed_config_is_checked_before_joining():
  import ml_collections
  import pytest

  from experiments.common import init_distributed

  base = {
      "auto": False,
      "coordinator": "",
      "num_processes": 1,
      "process_id": 0,
      "barrier_timeout_s": 10.0,
  }
  assert init_distributed(ml_collections.ConfigDict(base)) is False  # one process: nothing to join
  with pytest.raises(ValueError, match="process_id=2"):
    init_distributed(ml_collections.ConfigDict({**base, "num_processes": 2, "process_id": 2}))
  with pytest.raises(ValueError, match="coordinator"):
    init_distributed(
        ml_collections.ConfigDict({**base, "num_processes": 2, "coordinator": "nohost"})
    )


def test_batch_sharding_checks_device_counts():
  import pytest

  from superedge_jax.classifier import train

  assert train.batch_sharding(16, 1) is None
  with pytest.raises(ValueError, match="train.devices=99"):
    train.batch_sharding(16, 99)
