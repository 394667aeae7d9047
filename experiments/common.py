"""Small helpers shared by the experiment scripts (no library logic)."""

from __future__ import annotations

import os
import platform
import time

import jax


def device_info() -> dict:
  dev = jax.devices()[0]
  info = {
      "platform": dev.platform,
      "device": getattr(dev, "device_kind", str(dev)),
      "num_devices": jax.device_count(),
      "jax": jax.__version__,
      "host": platform.node(),
      "cpu_count": os.cpu_count(),
  }
  return info


def provenance() -> dict:
  """Where a figure comes from: the device, the date (UTC), the checkout's commit (with
  "+changes" where the working tree differs from it) and the command line that made it."""
  import datetime
  import shlex
  import subprocess
  import sys

  root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
  try:
    git = lambda *a: subprocess.run(  # noqa: E731
        ["git", *a], cwd=root, capture_output=True, text=True, timeout=10
    ).stdout.strip()
    commit = git("rev-parse", "--short=12", "HEAD") or None
    if commit and git("status", "--porcelain", "--untracked-files=no"):
      commit += "+changes"
  except (OSError, subprocess.SubprocessError):
    commit = None
  main = sys.modules.get("__main__")
  spec = getattr(main, "__spec__", None)
  argv = (["python", "-m", spec.name] if spec else [sys.argv[0]]) + sys.argv[1:]
  return {
      "device": device_info(),
      "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d"),
      "commit": commit,
      "command": shlex.join(argv),
  }


def device_memory_bytes() -> dict:
  try:
    stats = jax.devices()[0].memory_stats() or {}
  except Exception:  # CPU backends may not report
    stats = {}
  return {k: stats[k] for k in ("bytes_in_use", "peak_bytes_in_use", "bytes_limit") if k in stats}


def timed(fn, *args, repeats=3):
  """(compile_s, best_s, out): first call (compile + run), then the best of ``repeats`` warm calls."""
  t0 = time.perf_counter()
  out = jax.block_until_ready(fn(*args))
  compile_s = time.perf_counter() - t0
  best = float("inf")
  for _ in range(repeats):
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    best = min(best, time.perf_counter() - t0)
  return compile_s, best, out


from superedge_jax.core.files import write_json  # noqa: E402,F401  (re-exported for the scripts)


def policy_from_flag(name: str):
  """The locomotion policy a script's ``policy`` flag names (``sim.locomotion.policy_by_name``)."""
  from superedge_jax.sim.locomotion import policy_by_name

  return policy_by_name(name)


def print_device() -> dict:
  """Prints and returns the device line every benchmark starts with."""
  info = device_info()
  print(f"device: {info['device']} ({info['platform']}), jax {info['jax']}", flush=True)
  return info


def start_policy_bench(config):
  """Prints the device and loads the locomotion policy of a benchmark's ``config.policy``
  ("" = the shipped one): ``(device info, policy)``."""
  info = print_device()
  from superedge_jax.sim.locomotion import load_policy

  policy, _ = load_policy(config.policy or None)
  return info, policy


def save_results(path, info, rows) -> None:
  """Writes a benchmark's rows with its device info, date, commit and command line
  (:func:`provenance`; no-op when ``path`` is None)."""
  if path:
    write_json(path, {**provenance(), "device": info, "results": rows})


from superedge_jax.pipeline.cache import enable_compile_cache  # noqa: E402,F401  (re-exported for the scripts)


def init_distributed(d) -> bool:
  """``jax.distributed.initialize`` from a config section ``distributed`` (auto, coordinator,
  num_processes, process_id); True when several processes take part. Values are checked."""
  n, i = int(d.num_processes), int(d.process_id)
  if d.auto:
    jax.distributed.initialize()
    return _local_default()
  if n < 1 or not 0 <= i < n:
    raise ValueError(
        f"distributed.num_processes={n} must be >= 1 and distributed.process_id={i} in [0, {n})"
    )
  if n == 1:
    return False
  if not d.coordinator or ":" not in d.coordinator:
    raise ValueError(
        f"distributed.coordinator must be 'host:port' with num_processes={n}, got {d.coordinator!r}"
    )
  jax.distributed.initialize(coordinator_address=d.coordinator, num_processes=n, process_id=i)
  return _local_default()


def _local_default() -> bool:
  # each process computes on its own devices only (its chunks); arrays created without a
  # device would otherwise go to jax.devices()[0], which belongs to process 0
  jax.config.update("jax_default_device", jax.local_devices()[0])
  return jax.process_count() > 1


def wait_for_all_processes(name: str, timeout_s: float):
  """A barrier of the ``jax.distributed`` coordination service (no device collective, so
  processes may arrive hours apart, up to ``timeout_s``)."""
  from jax._src import distributed

  distributed.global_state.client.wait_at_barrier(name, int(timeout_s * 1000))


from superedge_jax.core.errors import INPUT_ERRORS, USAGE_EXIT  # noqa: E402


def script_name() -> str:
  import sys
  from pathlib import Path

  main = sys.modules.get("__main__")
  spec = getattr(main, "__spec__", None)
  return (spec.name.rsplit(".", 1)[-1] if spec else Path(sys.argv[0]).stem) or "script"


def check_out_folder(path, key: str) -> None:
  """Before any work: ``path`` (the config key ``key``) can be a folder this process writes,
  else one ValueError naming the key (a file there or above it, or a folder not writable)."""
  import os
  from pathlib import Path

  p = Path(path)
  for q in (p, *p.parents):
    if q.exists():
      if not q.is_dir():
        what = "is a file" if q == p else f"lies under the file {q}"
        raise ValueError(f"config.{key} {str(p)!r} {what}: name a folder")
      if not os.access(q, os.W_OK | os.X_OK):
        raise ValueError(f"config.{key} {str(p)!r}: {q} is not writable")
      return


def usage_exit(message) -> None:
  """Ends the script: ``<script>: error: <message>`` as one line on stderr, exit status 2."""
  import sys

  text = " ".join(str(message).split())  # one line, whatever the message held
  name = script_name()
  prefix = f"{name}: error: "
  if not text.startswith(prefix) and text.startswith(f"{name}: "):
    text = text[len(name) + 2 :]  # a library message that names the script already
  print(text if text.startswith(prefix) else prefix + text, file=sys.stderr, flush=True)
  sys.exit(USAGE_EXIT)


def guarded(main):
  """``main(argv)`` whose bad settings and inputs (:data:`INPUT_ERRORS`, or a ``sys.exit`` with a
  message) end in one line and exit status 2 (:func:`usage_exit`); SUPEREDGE_TRACEBACK=1 shows
  the whole traceback instead."""
  import os

  def run(argv):
    try:
      return main(argv)
    except INPUT_ERRORS as e:
      if os.environ.get("SUPEREDGE_TRACEBACK"):
        raise
      usage_exit(e)
    except SystemExit as e:
      if isinstance(e.code, str):
        usage_exit(e.code)
      raise

  return run


def run_app(main) -> None:
  """``absl.app.run(main)`` for a script with absl flags, except that ``--help`` (or ``-h``)
  prints the calling script's docstring and its flags and exits 0 (absl's own help exits 1),
  and a bad setting or input ends in one line and exit status 2 (:func:`guarded`)."""
  import sys

  from absl import app, flags

  if any(a in ("-h", "--help", "--helpshort", "--helpfull") for a in sys.argv[1:]):
    doc = sys.modules["__main__"].__doc__ or ""
    keys = config_keys_help(flags.FLAGS["config"].value) if "config" in flags.FLAGS else ""
    own = flags.FLAGS.main_module_help().strip()
    print(
        doc.strip()
        + (f"\n\nkeys (--config.<key>=<value>), with their defaults:\n{keys}" if keys else "")
        + (f"\n\nflags:\n{own}" if own else "")
    )
    sys.exit(0)
  app.run(guarded(main))


def key_meanings() -> dict:
  """``{dotted key: meaning}`` of the stage configs' keys, from the comments beside their
  definitions (``superedge_jax.core.meanings``)."""
  from superedge_jax.classifier import study as classifier_study
  from superedge_jax.classifier import encoding as classifier_encoding
  from superedge_jax.classifier import train
  from superedge_jax.core import meanings
  from superedge_jax.navigation import study as navigation_study
  from superedge_jax.pipeline import presets
  from superedge_jax.planning import risk
  from superedge_jax.rollout import config as rollout_config

  sections = {name: [cls] for name, cls in rollout_config.SECTIONS.items()}
  sections.update(
      collect=[rollout_config.CollectConfig],
      train=[train.TrainConfig, classifier_study],
      spec=[classifier_encoding.InputSpec],
      video=[presets.get_config],
      pipeline=[presets.get_config],  # a program's main-job section
      nav=[navigation_study.NavigationConfig, risk.NavConfig, navigation_study.get_config],
  )
  top = [presets.get_config, navigation_study.NavigationConfig, risk.NavConfig]
  top += [navigation_study.get_config]
  out = meanings.meanings(sections, top)
  for key, field in navigation_study.SWEEPS.items():  # a swept field's config key
    for k in [k for k in out if k == field or k.endswith(f".{field}")]:
      out.setdefault(k[: -len(field)] + key, out[k])
  return out


def _meaning(key: str, known: dict):
  """A key's meaning: of its section and name (the deepest such pair), or of a top-level name."""
  parts = key.split(".")
  for i in range(len(parts) - 1):
    if ".".join(parts[i:]) in known:
      return known[".".join(parts[i:])]
  return known.get(key)


def config_keys_help(config, prefix: str = "", known=None) -> str:
  """Every key of a ConfigDict, nested ones dotted, with its default and (where its definition
  says) its meaning: one line each."""
  if config is None or not hasattr(config, "items"):
    return ""
  known = key_meanings() if known is None else known
  lines = []
  for k, v in sorted(config.items()):
    if hasattr(v, "items"):
      lines.append(config_keys_help(v, f"{prefix}{k}.", known))
    else:
      what = _meaning(f"{prefix}{k}", known)
      lines.append(f"  {prefix}{k} = {v!r}" + (f"  # {what}" if what else ""))
  return "\n".join(x for x in lines if x)


def config_main(config, name: str, run, show):
  """The ``main(argv)`` of a config script: ``run(config.value, log=print)``, its result printed
  with ``show``; a bad config value or a missing path ends the script in one line naming ``name``.
  """
  import sys

  from absl import logging

  def main(argv):
    del argv
    logging.set_verbosity(logging.WARNING)  # orbax logs every checkpoint step at INFO
    print_device()
    try:
      res = run(config.value, log=lambda s: print(s, flush=True))
    except (ValueError, FileNotFoundError) as e:  # a bad value, or a path that is not there
      sys.exit(f"{name}: error: {e}")
    print(show(res))

  return main


def define_config(default):
  """The script's ``--config`` flag, locked: ``default`` a ``FILE[:PRESET]`` (a config file,
  ``--config=`` picks another) or a ConfigDict (the script's own keys). A ``--config.<key>``
  override of a key the config does not have, or a config file that does not load, ends the
  script in one line naming it (config_flags would raise a chain of tracebacks while the
  script is imported)."""
  import sys
  from pathlib import Path

  from ml_collections import config_flags

  from superedge_jax.pipeline.cli import override_error

  msg = override_error(sys.argv[1:], default)
  if msg:
    usage_exit(msg)
  if isinstance(default, str):
    return config_flags.DEFINE_config_file("config", default, lock_config=True)
  return config_flags.DEFINE_config_dict("config", default, lock_config=True)


def run_config_app(default, main) -> None:
  """Defines ``--config`` from ``default`` (:func:`define_config`) and runs ``main(config)``
  under absl: the form of a script whose module is also imported (the benchmarks), since a
  flag defined at import would clash with another module's ``--config``."""
  from absl import logging

  flag = define_config(default)

  def run(argv):
    del argv
    logging.set_verbosity(logging.WARNING)
    main(flag.value)

  run_app(run)


def staged_main(flag, run_class, name: str):
  """``main(argv)`` of a script whose config runs as pieces (``superedge_studies.staged``): absl's
  INFO lines off, the compile cache on, the run; exit 0 once every piece is done, 3 when the
  time budget stopped it, one line for a bad setting."""

  def main(argv):
    del argv
    import sys
    from absl import logging

    logging.set_verbosity(logging.WARNING)
    enable_compile_cache(flag.value.pipeline.compile_cache)
    print_device()
    try:
      done = run_class(flag.value, log=lambda s: print(s, flush=True)).run()
    except ValueError as e:
      sys.exit(f"{name}: error: {e}")
    sys.exit(0 if done else 3)

  return main
