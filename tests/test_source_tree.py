"""usdretarget imported from a bare source checkout (the repository root first on ``sys.path``, as benchmark
scripts and ``python -m`` from the root do) still finds its top-level ``schemas/`` and ``sample_stages/``."""

import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]

PROBE = """
import sys
sys.path.insert(0, sys.argv[1])
import usdretarget
from usdretarget.sample_stages import face
from usdretarget.usd.schemas import plugin_folder
from pxr import Usd
stage = Usd.Stage.CreateInMemory()
prim = stage.DefinePrim("/G", "RetargetGraph")
print(usdretarget.__file__)
print((plugin_folder() / "plugInfo.json").is_file(), prim.IsA(Usd.Typed), hasattr(face, "__file__"))
"""


def test_import_from_the_repository_root_finds_schemas_and_sample_stages():
    proc = subprocess.run([sys.executable, "-c", PROBE, str(REPO_ROOT)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    where, checks = proc.stdout.strip().splitlines()
    assert Path(where).resolve() == REPO_ROOT / "usdretarget" / "__init__.py"
    assert checks == "True True True"


def test_nothing_is_mapped_when_the_subpackages_resolve():
    from usdretarget._source_tree import map_top_level_packages

    assert map_top_level_packages("usdretarget", str(REPO_ROOT / "usdretarget" / "__init__.py")) == []
