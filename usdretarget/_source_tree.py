"""Importing usdretarget straight from a source checkout (``sys.path`` holding the repository root).

The top-level ``schemas/`` and ``sample_stages/`` folders install as the ``usdretarget.schemas`` and
``usdretarget.sample_stages`` packages (a ``package-dir`` mapping in ``pyproject.toml``). An installed wheel and an
editable install find them; a bare checkout on ``sys.path`` (a benchmark script, ``python -m`` from the repository
root) does not, because they are not inside ``usdretarget/``. :func:`map_top_level_packages` maps them there.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

#: Subpackages of usdretarget that live at the top level of the source tree.
TOP_LEVEL_SUBPACKAGES = ("schemas", "sample_stages")


def map_top_level_packages(package: str, package_file: str) -> list[str]:
    """For each of :data:`TOP_LEVEL_SUBPACKAGES` that no finder resolves under ``package``, register the folder of
    that name beside the package folder (when it holds an ``__init__.py``) as ``package.<name>``; returns the names
    mapped (empty when installed)."""
    root = Path(package_file).resolve().parent.parent
    mapped = []
    for name in TOP_LEVEL_SUBPACKAGES:
        full = f"{package}.{name}"
        init = root / name / "__init__.py"
        if full in sys.modules or not init.is_file() or importlib.util.find_spec(full) is not None:
            continue
        spec = importlib.util.spec_from_file_location(full, init, submodule_search_locations=[str(init.parent)])
        module = importlib.util.module_from_spec(spec)
        sys.modules[full] = module
        spec.loader.exec_module(module)
        mapped.append(name)
    return mapped
