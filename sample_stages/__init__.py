"""Ready-to-run sample shots (package data) and their generator.

``shot/`` is made by :mod:`usdretarget.sample_stages.generate` (``python -m usdretarget.sample_stages.generate``)
from the procedural face of :mod:`usdretarget.sample_stages.face`; ``usdretarget demo`` copies it and runs it.
"""
