"""Generators of the sample shots shipped in :mod:`usdretarget.sample_stages` (run ``python -m usdretarget.samples``)."""
