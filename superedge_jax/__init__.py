"""superedge_jax: SuperEdge traversability learning with batched MJX rollouts."""

import contextlib as _contextlib
import io as _io
import sys as _sys

__version__ = "0.1.0"

# MuJoCo prints a notice on import when its optional Warp backend (warp-lang, mujoco-warp) is
# not installed. The project steps MJX's JAX implementation, so those two lines are dropped;
# anything else MuJoCo prints on import is passed on.
_OPTIONAL_BACKEND_NOTICES = ("Failed to import warp:", "Failed to import mujoco_warp:")


def _import_mujoco_quietly():
  buf = _io.StringIO()
  with _contextlib.redirect_stdout(buf):
    import mujoco  # noqa: F401
    from mujoco import mjx  # noqa: F401
  for line in buf.getvalue().splitlines():
    if not line.startswith(_OPTIONAL_BACKEND_NOTICES):
      print(line, file=_sys.stdout)


_import_mujoco_quietly()
