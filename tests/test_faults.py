"""A collection killed mid-run (SIGKILL) on 2 devices resumes on 1 device to the dataset an
uninterrupted 1-device run writes for the same seed; two processes joined by
``jax.distributed`` write that same dataset between them."""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
ARGS = [
    "--config.collect.terrain=tiny_train",
    "--config.collect.sensors=lidar",
    "--config.collect.num_envs=2",
    "--config.collect.replans_per_chunk=2",
    "--config.collect.control_per_replan=10",
    "--config.collect.lidar_every=5",
    "--config.collect.sample_every=5",
    "--config.collect.rollout_timeout_s=0.3",
    "--config.collect.max_path_len=24",
    "--config.lidar.azimuth_steps=24",
    "--config.lidar.max_range=5.0",
    "--config.memory.capacity=1024",
    "--config.graph.num_nodes=60",
    "--config.graph.goal_band=1.0",
    "--config.edges.min_samples=2",
    "--config.policy=zero",
    "--config.seed=4",
]
CHUNKS = 6


def _cmd(out, cache):
  return [
      sys.executable,
      "-m",
      "experiments.collect",
      f"--config.out={out}",
      f"--config.num_chunks={CHUNKS}",
      f"--config.compile_cache={cache}",
      *ARGS,
  ]


def _env(devices):
  env = dict(os.environ, JAX_PLATFORMS="cpu")
  env["XLA_FLAGS"] = (
      env.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={devices}"
  ).strip()
  return env


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
  """(dataset folder, compile cache): an uninterrupted 1-device run."""
  tmp = tmp_path_factory.mktemp("faults")
  cache, ref = tmp / "cache", tmp / "ref"
  subprocess.run(_cmd(ref, cache), cwd=ROOT, env=_env(1), check=True, capture_output=True)
  return ref, cache


def _assert_same_dataset(ref, other):
  names = sorted(x.name for x in ref.glob("chunk_*.npz"))
  assert names == sorted(x.name for x in other.glob("chunk_*.npz")) and len(names) == CHUNKS
  for n in names:
    with np.load(ref / n) as a, np.load(other / n) as b:
      assert a.files == b.files
      for k in a.files:
        if a[k].dtype.kind == "f":
          # rtol too: the energies (J/m, hundreds) are float32 sums whose last bits follow the program's fusion
          np.testing.assert_allclose(a[k], b[k], rtol=1e-5, atol=1e-4, err_msg=f"{n}:{k}")
        else:
          np.testing.assert_array_equal(a[k], b[k], err_msg=f"{n}:{k}")


@pytest.mark.slow
def test_killed_collection_resumes_to_the_uninterrupted_dataset(reference, tmp_path):
  ref, cache = reference
  cut = tmp_path / "cut"
  p = subprocess.Popen(
      _cmd(cut, cache), cwd=ROOT, env=_env(2), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
  )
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
  assert not list(cut.glob(".chunk_*"))  # a half-written chunk of the killed run was redone
  _assert_same_dataset(ref, cut)


@pytest.mark.slow
def test_two_processes_with_jax_distributed_write_the_same_dataset(reference, tmp_path):
  ref, cache = reference
  out = tmp_path / "dist"
  with socket.socket() as sock:
    sock.bind(("localhost", 0))
    port = sock.getsockname()[1]
  dist = [
      f"--config.distributed.coordinator=localhost:{port}",
      "--config.distributed.num_processes=2",
  ]
  procs = [
      subprocess.Popen(
          _cmd(out, cache) + dist + [f"--config.distributed.process_id={i}"],
          cwd=ROOT,
          env=_env(1),
          stdout=subprocess.PIPE,
          stderr=subprocess.PIPE,
      )
      for i in range(2)
  ]
  outs = [p.communicate(timeout=600) for p in procs]
  for p, (_, err) in zip(procs, outs):
    assert p.returncode == 0, err.decode()[-3000:]
  assert (out / "collect.json").exists() and (out / "collect.1.json").exists()
  assert (
      b'"examples"' in outs[0][0] and b'"examples"' not in outs[1][0]
  )  # process 0 prints the summary
  _assert_same_dataset(ref, out)
