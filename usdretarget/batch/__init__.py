"""Many shots at once: ``usdretarget batch`` and ``usdretarget test``.

:func:`run_batch` plans and runs shots on a local process pool or a Dask cluster (:mod:`.runner`), in the order
their shared models need (:mod:`.plan`); :mod:`.shots` reads the arguments, :mod:`.worker` is what runs in a
worker, :mod:`.report` is the summary, :mod:`.golden` compares generated layers with golden ones and
:mod:`.junit` writes the JUnit XML CI servers read.
"""

from usdretarget.batch.report import BatchReport, ShotResult
from usdretarget.batch.runner import run_batch

__all__ = ["BatchReport", "ShotResult", "run_batch"]
