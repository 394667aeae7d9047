"""Runs ``python -m <module> --help`` for every module named on the command line, as separate
processes forked from one parent that has imported the libraries they share (JAX, MuJoCo,
Flax, the package), so each one pays for its own script only. Prints one JSON line per module:
``{"module", "returncode", "output"}``. With ``--args JSON`` (a list of ``[module, [arg, ...]]``)
each module runs with its own arguments instead of ``--help``. Started as a subprocess by tests/test_docs.py (never
forked from a process whose JAX backend is running: the parent starts none)."""

import importlib
import json
import os
import pkgutil
import runpy
import sys


def _preimport():
  import experiments.common  # noqa: F401  (jax, absl, the package's data stage)
  import superedge_jax

  for m in pkgutil.walk_packages(superedge_jax.__path__, "superedge_jax."):
    importlib.import_module(m.name)


def _child(module: str, write_fd: int, args=("--help",)) -> None:
  os.dup2(write_fd, 1)
  os.dup2(write_fd, 2)
  sys.argv = [module, *args]
  code = 0
  try:
    runpy.run_module(module, run_name="__main__", alter_sys=True)
  except SystemExit as e:
    code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    if not isinstance(e.code, int) and e.code is not None:
      print(e.code)
  except BaseException as e:  # noqa: BLE001 (reported to the parent as a failure)
    import traceback

    traceback.print_exception(e)
    code = 1
  sys.stdout.flush()
  sys.stderr.flush()
  os._exit(code)


def _run(module: str, args=("--help",)) -> dict:
  r, w = os.pipe()
  pid = os.fork()
  if pid == 0:
    os.close(r)
    _child(module, w, args)
  os.close(w)
  chunks = []
  while chunk := os.read(r, 65536):
    chunks.append(chunk)
  os.close(r)
  _, status = os.waitpid(pid, 0)
  return {
      "module": module,
      "returncode": os.waitstatus_to_exitcode(status),
      "output": b"".join(chunks).decode(errors="replace"),
  }


if __name__ == "__main__":
  sys.path.insert(0, os.getcwd())
  _preimport()
  if sys.argv[1:2] == ["--args"]:  # one JSON list of [module, [arg, ...]] pairs
    for m, args in json.loads(sys.argv[2]):
      print(json.dumps({**_run(m, args), "args": args}), flush=True)
  else:
    for m in sys.argv[1:]:
      print(json.dumps(_run(m)), flush=True)
