"""The built wheel carries what an installed package reads: the terrain distributions and the
assets (not only an editable checkout, whose terrains/ is the repository's own)."""

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_an_installed_wheel_loads_the_terrain_distributions(tmp_path):
  src = tmp_path / "src"  # a copy of the source tree: the build writes its build/ there
  src.mkdir()
  for part in ("pyproject.toml", "README.md"):
    shutil.copy(ROOT / part, src / part)
  ignore = shutil.ignore_patterns("__pycache__", "*.egg-info")
  for part in ("superedge_jax", "terrains"):
    shutil.copytree(ROOT / part, src / part, symlinks=True, ignore=ignore)
  subprocess.run(
      [sys.executable, "-m", "pip", "wheel", "-q", str(src), "--no-deps", "--no-build-isolation"]
      + ["-w", str(tmp_path / "dist")],
      check=True,
      capture_output=True,
  )
  (wheel,) = (tmp_path / "dist").glob("superedge_jax-*.whl")
  names = zipfile.ZipFile(wheel).namelist()
  shipped = {Path(n).name for n in names if n.startswith("superedge_jax/terrains/")}
  assert shipped == {p.name for p in (ROOT / "terrains").glob("*.json")}
  assert "superedge_jax/assets/anymal_policy.npz" in names
  shipped = [
      p.relative_to(ROOT).as_posix()
      for p in (ROOT / "superedge_jax/assets/classifiers").rglob("*")
      if p.is_file()
  ]
  assert shipped and set(shipped) <= set(names), sorted(set(shipped) - set(names))[:5]
  site = tmp_path / "site"
  zipfile.ZipFile(wheel).extractall(site)
  probe = (
      "import json; from superedge_jax.sim import terrain;"
      "d = terrain.load_distribution('nav_test');"
      "print(json.dumps([str(terrain.terrains_dir()), d.name, sorted(p.stem for p in terrain.terrains_dir().glob('*.json'))]))"
  )
  out = subprocess.run(
      [sys.executable, "-c", probe],
      cwd=tmp_path,  # not the checkout: only the installed copy is on the path
      env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin", "JAX_PLATFORMS": "cpu"},
      check=True,
      capture_output=True,
      text=True,
  ).stdout
  where, name, listed = json.loads(out.strip().splitlines()[-1])
  assert Path(where).is_relative_to(site) and name == "nav_test"
  assert "train" in listed
