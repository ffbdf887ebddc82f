"""Pictures of a retargeted shot with matplotlib (the ``plot`` extra: ``pip install "usdretarget[plot]"``).

:mod:`usdretarget.usd.retargeted_shot` reads what to show from the stage (the USD layer);
:mod:`usdretarget.plot.curves` draws the retargeted curves with their confidence; :mod:`usdretarget.plot.mesh`
draws the deformed character beside the capture at one frame. Drawing uses matplotlib's Agg backend (no display needed).
"""

from __future__ import annotations

from usdretarget.errors import InputError

__all__ = ["require_matplotlib"]

INSTALL_HINT = 'pip install "usdretarget[plot]"'


def require_matplotlib():
    """``matplotlib.pyplot`` on the Agg backend; InputError saying how to install it when it is missing."""
    try:
        import matplotlib
    except ImportError:
        raise InputError(f"plot needs matplotlib, which is not installed: {INSTALL_HINT}") from None
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt
