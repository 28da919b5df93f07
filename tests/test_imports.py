"""The layering: the controller runs without the simulator or Gymnasium, so it can run on a robot."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Every module of atlas_env.controller, found by walking the package (a new module is checked without
# being listed here), imported in a fresh interpreter that then reports what else got imported.
_IMPORT_ALL = """
import importlib, json, pkgutil, sys
import atlas_env.controller as controller
names = [m.name for m in pkgutil.walk_packages(controller.__path__, controller.__name__ + ".")]
for name in names:
    importlib.import_module(name)
print(json.dumps({"modules": names,
                  "forbidden": sorted(m for m in sys.modules if m.split(".")[0] in ("mujoco", "gymnasium"))}))
"""


def _run(code: str) -> str:
    """Run ``code`` in a fresh interpreter on this tree's ``atlas_env``; its stdout."""
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert result.returncode == 0, result.stderr
    return result.stdout


# Compiled submodules (built by the install, so not beside the sources in an editable install).
COMPILED = {"_core"}


def test_no_controller_module_imports_mujoco_or_gymnasium():
    report = json.loads(_run(_IMPORT_ALL))
    on_disk = {p.stem for p in (ROOT / "atlas_env" / "controller").glob("*.py") if p.stem != "__init__"} | COMPILED
    assert {n.rsplit(".", 1)[1] for n in report["modules"]} == on_disk  # the walk saw every module
    assert report["forbidden"] == []


def test_importing_atlas_env_alone_imports_neither():
    out = _run("import sys, atlas_env, atlas_env.constants; "
               "print(sorted(m for m in sys.modules if m.split('.')[0] in ('mujoco', 'gymnasium')))")
    assert out.strip() == "[]"


def test_the_env_registers_with_gymnasium_imported_first_or_by_module_id():
    _run("import gymnasium as gym; import atlas_env; assert gym.spec('AtlasWalk-v1').entry_point.endswith("
         "'AtlasWalkEnv'); assert gym.spec('AtlasStand-v0').entry_point.endswith('AtlasStandEnv')")
    _run("import atlas_env; import gymnasium as gym; "
         "assert gym.make('atlas_env.envs:AtlasWalk-v1').spec.id == 'AtlasWalk-v1'")
