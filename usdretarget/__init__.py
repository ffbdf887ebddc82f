"""usdretarget: semi-supervised facial animation retargeting (Bouaziz & Pauly 2014) for USD pipelines.

Importing the package registers the usdretarget USD schemas with ``Plug.Registry`` (before any stage is
opened); the mathematics lives in :mod:`usdretarget.model` and never imports ``pxr``.
"""

__version__ = "0.1.0"

__all__ = ["Retargeter", "__version__"]


def _register_schemas() -> None:
    try:
        from usdretarget.usd.schemas import register_schemas
    except ModuleNotFoundError as exc:  # pragma: no cover - only while the usd layer is being built
        if exc.name and exc.name.startswith("usdretarget"):
            return
        raise
    register_schemas()


_register_schemas()


def __getattr__(name):
    if name == "Retargeter":
        from usdretarget.model.retargeter import Retargeter

        return Retargeter
    raise AttributeError(f"module 'usdretarget' has no attribute {name!r}")
