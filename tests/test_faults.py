"""A collection killed mid-run (SIGKILL) on 2 devices resumes on 1 device to the dataset an
uninterrupted 1-device run writes for the same seed."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
ARGS = ["--config.collect.terrain=tiny_train", "--config.collect.num_envs=2", "--config.collect.replans_per_chunk=2",
        "--config.collect.control_per_replan=10", "--config.collect.lidar_every=5", "--config.collect.sample_every=5",
        "--config.collect.rollout_timeout_s=0.3", "--config.collect.max_path_len=24", "--config.lidar.azimuth_steps=24",
        "--config.lidar.max_range=5.0", "--config.memory.capacity=1024", "--config.graph.num_nodes=60",
        "--config.graph.goal_band=1.0", "--config.edges.min_samples=2", "--config.policy=zero", "--config.seed=4"]
CHUNKS = 6


def _cmd(out, cache):
  return [sys.executable, "-m", "experiments.collect", f"--config.out={out}", f"--config.num_chunks={CHUNKS}",
          f"--config.compile_cache={cache}", *ARGS]


def _env(devices):
  env = dict(os.environ, JAX_PLATFORMS="cpu")
  env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={devices}").strip()
  return env


def test_killed_collection_resumes_to_the_uninterrupted_dataset(tmp_path):
  cache = tmp_path / "cache"
  ref, cut = tmp_path / "ref", tmp_path / "cut"
  subprocess.run(_cmd(ref, cache), cwd=ROOT, env=_env(1), check=True, capture_output=True)
  p = subprocess.Popen(_cmd(cut, cache), cwd=ROOT, env=_env(2), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
  t0 = time.time()
  while not (cut / "chunk_00000.npz").exists():
    assert p.poll() is None, p.stderr.read().decode()[-2000:]
    assert time.time() - t0 < 600
    time.sleep(0.02)
  p.send_signal(signal.SIGKILL)
  p.wait()
  done = sorted(x.name for x in cut.glob("chunk_*.npz"))
  assert 1 <= len(done) < CHUNKS  # killed mid-run
  subprocess.run(_cmd(cut, cache), cwd=ROOT, env=_env(1), check=True, capture_output=True)
  names = sorted(x.name for x in ref.glob("chunk_*.npz"))
  assert names == sorted(x.name for x in cut.glob("chunk_*.npz")) and len(names) == CHUNKS
  assert not list(cut.glob(".chunk_*"))  # a half-written chunk of the killed run was redone
  for n in names:
    with np.load(ref / n) as a, np.load(cut / n) as b:
      assert a.files == b.files
      for k in a.files:
        if a[k].dtype.kind == "f":
          np.testing.assert_allclose(a[k], b[k], atol=1e-4, err_msg=f"{n}:{k}")
        else:
          np.testing.assert_array_equal(a[k], b[k], err_msg=f"{n}:{k}")
