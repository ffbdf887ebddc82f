"""The wheel ships every package of the source tree: ``pyproject.toml`` lists packages explicitly (the top-level
folders are mapped into ``usdretarget``), so a new subpackage that is not listed would be missing from a
non-editable install."""

import tomllib
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


def _source_packages(config: dict) -> set[str]:
    """Dotted names of every folder holding an ``__init__.py`` under each folder of the package-dir mapping."""
    names = set()
    for package, folder in config["tool"]["setuptools"]["package-dir"].items():
        base = REPO_ROOT / folder
        for init in base.rglob("__init__.py"):
            names.add(".".join((package, *init.parent.relative_to(base).parts)))
    return names


def test_every_source_package_is_listed_in_pyproject():
    config = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())
    listed = set(config["tool"]["setuptools"]["packages"])
    missing = sorted(_source_packages(config) - listed)
    assert not missing, f"pyproject.toml [tool.setuptools] packages lacks {missing}"
