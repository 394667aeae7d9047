"""Pack a locomotion workdir into one tar to move a training between machines: the newest
checkpoint only (enough to resume), the learning curve, the run log and the policy.

  python -m experiments.pack_locomotion --config.workdir=runs/locomotion --config.tar=/path/to/loc.tar [--config.cache=DIR]
  tar xf /path/to/loc.tar          # on the other machine, from the same working directory
"""

import ml_collections

from experiments.common import define_config, run_app
from superedge_jax.sim.locomotion.training import pack

_CONFIG = define_config(
    ml_collections.ConfigDict({"workdir": "runs/locomotion", "tar": "", "cache": ""})
)


def main(argv):
  del argv
  c = _CONFIG.value
  if not c.tar:
    raise SystemExit("pack_locomotion: error: config.tar: the tar file to write is required")
  try:
    print(pack(c.workdir, c.tar, c.cache or None))
  except FileNotFoundError as e:
    raise SystemExit(f"pack_locomotion: error: {e}") from None


if __name__ == "__main__":
  run_app(main)
