"""usdretarget: semi-supervised facial animation retargeting (Bouaziz & Pauly 2014) for USD pipelines.

Importing the package registers the usdretarget USD schemas with ``Plug.Registry`` (before any stage is
opened); the mathematics lives in :mod:`usdretarget.model` and never imports ``pxr``.
"""

__version__ = "0.1.0"

__all__ = ["Retargeter", "suggest_frames", "__version__"]


from usdretarget._source_tree import map_top_level_packages as _map_top_level_packages  # noqa: E402

_map_top_level_packages(__name__, __file__)  # schemas/, sample_stages/ when imported from a bare checkout

from usdretarget.usd.schemas import register_schemas as _register_schemas  # noqa: E402

_register_schemas()


def __getattr__(name):
    if name == "Retargeter":
        from usdretarget.model.retargeter import Retargeter

        return Retargeter
    if name == "suggest_frames":
        from usdretarget.model.suggest import suggest_frames

        return suggest_frames
    raise AttributeError(f"module 'usdretarget' has no attribute {name!r}")
