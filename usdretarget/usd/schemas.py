"""Registration of the usdretarget codeless USD schemas (top-level ``schemas/`` in the source tree, installed as the
``usdretarget.schemas`` package data).

``import usdretarget`` calls :func:`register_schemas` before any stage is opened. USD builds its schema
registry once, on first use, so registering after a stage was opened (inside a DCC that imported and used
``pxr`` first) leaves the types unknown; :func:`ensure_registered` then raises a
:class:`~usdretarget.errors.SchemaRegistrationError` that says how to fix it (``PXR_PLUGINPATH_NAME``).
"""

from __future__ import annotations

import logging
from importlib import resources
from pathlib import Path

from pxr import Plug, Usd

from usdretarget.errors import SchemaRegistrationError

__all__ = [
    "SCHEMA_TYPES",
    "API_SCHEMAS",
    "register_schemas",
    "ensure_registered",
    "schemas_registered",
    "plugin_folder",
]

_log = logging.getLogger("usdretarget.usd.schemas")

#: Concrete typed schemas of the plugin (prim type names).
SCHEMA_TYPES = (
    "RetargetGraph",
    "RetargetNode",
    "RetargetLabel",
    "RetargetUnlabeledSource",
    "RetargetModel",
    "RetargetChannelMap",
)
#: Single-apply API schemas of the plugin.
API_SCHEMAS = ("MocapMarkersAPI",)

_registered = False


def plugin_folder() -> Path:
    """Folder holding ``plugInfo.json`` and ``generatedSchema.usda`` (the ``usdretarget.schemas`` package)."""
    folder = resources.files("usdretarget.schemas")
    path = Path(str(folder))
    if not (path / "plugInfo.json").is_file():
        raise SchemaRegistrationError(
            f"usdretarget schema plugin not found as a folder on disk ({folder}); install the package "
            "unzipped or set PXR_PLUGINPATH_NAME to a folder holding usdretarget/schemas/plugInfo.json"
        )
    return path


def schemas_registered() -> bool:
    """True when USD's schema registry knows every usdretarget type."""
    reg = Usd.SchemaRegistry()
    return all(reg.FindConcretePrimDefinition(t) is not None for t in SCHEMA_TYPES) and all(
        reg.FindAppliedAPIPrimDefinition(t) is not None for t in API_SCHEMAS
    )


def register_schemas() -> bool:
    """Register the plugin with ``Plug.Registry`` (idempotent). Returns :func:`schemas_registered`.

    Never raises for a late registration (so ``import usdretarget`` works inside any host); it logs a
    warning, and :func:`ensure_registered` raises where the types are needed.
    """
    global _registered
    if not _registered:
        Plug.Registry().RegisterPlugins(str(plugin_folder()))
        _registered = True
    ok = schemas_registered()
    if not ok:
        _log.warning(_late_message())
    return ok


def ensure_registered() -> None:
    """Raise SchemaRegistrationError unless every usdretarget schema type is known to USD."""
    if not _registered:
        register_schemas()
    if not schemas_registered():
        raise SchemaRegistrationError(_late_message())


def _late_message() -> str:
    try:
        where = str(plugin_folder())
    except SchemaRegistrationError:
        where = "<site-packages>/usdretarget/schemas"
    return (
        "usdretarget USD schemas (RetargetGraph, RetargetNode, MocapMarkersAPI, ...) are unknown to USD: "
        "they were registered after USD built its schema registry (pxr was used before `import usdretarget`). "
        f"Import usdretarget before opening any stage, or add {where} to the environment variable "
        "PXR_PLUGINPATH_NAME before the host application starts."
    )
