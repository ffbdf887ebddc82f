"""Readable views of a list of :class:`~usdretarget.usd.diff.Difference`: per attribute, and in runs.

:func:`summarize` gives one :class:`SummaryRecord` per attribute whose time samples differ (samples
differing n of N, the time range, the largest |a-b| with its time, index and channel name) and one per
other difference (property additions/removals grouped per prim). :func:`group_samples` keeps every
non-sample difference and folds runs of consecutive differing time samples of one attribute and one kind
into a :class:`SampleRun`. Both take the list :func:`~usdretarget.usd.diff.diff_layers` returns, in its
order, and keep that order (by path). Times are stage time codes; |a-b| is in the attribute's units.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from pxr import Sdf

from usdretarget.usd.diff import SAMPLE_KINDS, Difference, fmt_time, numeric

__all__ = ["SampleRun", "SummaryRecord", "difference_record", "group_samples", "json_value", "summarize"]


def _fmt_max(max_abs: float, time: float | None, index, channel: str | None) -> str:
    text = f"max |a-b| = {max_abs:.6g}"
    if time is not None:
        text += f" @ {fmt_time(time)}"
    if index:
        text += f" at {tuple(index)}"
    if channel:
        text += f" [{channel}]"
    return text


def _split(path: str) -> tuple[str, str | None]:
    """``(prim path, property name or None)`` of a diff path (``/`` is the layer)."""
    if path in ("", "/"):
        return "/", None
    spath = Sdf.Path(path)
    if spath.IsPropertyPath():
        return str(spath.GetPrimPath()), spath.name
    return path, None


@dataclass(frozen=True)
class SummaryRecord:
    """One line of a summary.

    ``kind`` is ``"samples"`` for an attribute's time-sample differences, otherwise the difference kind
    (``prim-added``, ``layer-metadata``, ...). ``count``: differences summarised. For ``"samples"``:
    ``samples_differ`` of ``samples_total`` times (union of both inputs) differ -- ``samples_value`` by
    value, ``samples_added`` only in b, ``samples_removed`` only in a -- between ``first_time`` and
    ``last_time``; ``max_abs`` (None without value differences) at ``max_time``, element ``max_index``,
    channel ``channel``. Other kinds carry ``message`` (and ``max_abs``... for numeric defaults)."""

    path: str
    kind: str
    count: int
    message: str = ""
    samples_total: int | None = None
    samples_differ: int = 0
    samples_value: int = 0
    samples_added: int = 0
    samples_removed: int = 0
    first_time: float | None = None
    last_time: float | None = None
    max_abs: float | None = None
    max_time: float | None = None
    max_index: tuple[int, ...] | None = None
    channel: str | None = None

    @property
    def prim(self) -> str:
        return _split(self.path)[0]

    @property
    def attribute(self) -> str | None:
        return _split(self.path)[1]

    def __str__(self) -> str:
        if self.kind != "samples":
            return f"{self.path}: {self.kind}: {self.message}"
        text = (f"{self.path}: {self.samples_differ} of {self.samples_total} samples differ in "
                f"[{fmt_time(self.first_time)}, {fmt_time(self.last_time)}]")
        parts = [(self.samples_value, "by value"), (self.samples_added, "only in b"),
                 (self.samples_removed, "only in a")]
        parts = [f"{n} {what}" for n, what in parts if n]
        if len(parts) > 1 or not self.samples_value:
            text += f" ({', '.join(parts)})"
        if self.max_abs is not None:
            text += "; " + _fmt_max(self.max_abs, self.max_time, self.max_index, self.channel)
        return text

    def to_json(self) -> dict:
        """The record as JSON-ready values (numbers as numbers, ``inf`` as the string ``"inf"``)."""
        prim, attr = _split(self.path)
        out = {"path": self.path, "prim": prim, "attribute": attr, "kind": self.kind, "count": self.count}
        if self.kind == "samples":
            out.update(samples_differ=self.samples_differ, samples_total=self.samples_total,
                       samples_value=self.samples_value, samples_added=self.samples_added,
                       samples_removed=self.samples_removed, first_time=self.first_time,
                       last_time=self.last_time)
        else:
            out["message"] = self.message
        if self.max_abs is not None:
            out.update(max_abs=_json_float(self.max_abs), max_time=self.max_time,
                       max_index=list(self.max_index or ()), channel=self.channel)
        return out


@dataclass(frozen=True)
class SampleRun:
    """Consecutive differing time samples of one attribute and one kind (consecutive among the times of
    either input): ``count`` of ``samples_total`` samples, times ``first_time``..``last_time``, the largest
    |a-b| (value differences) at ``max_time``, ``max_index``, ``channel``."""

    path: str
    kind: str
    count: int
    samples_total: int | None
    first_time: float
    last_time: float
    max_abs: float | None = None
    max_time: float | None = None
    max_index: tuple[int, ...] | None = None
    channel: str | None = None

    def __str__(self) -> str:
        span = f"{self.path} @ [{fmt_time(self.first_time)}, {fmt_time(self.last_time)}]: {self.kind}: "
        of = f" of {self.samples_total}" if self.samples_total else ""
        if self.kind == "sample-value":
            text = f"{self.count}{of} samples differ"
            if self.max_abs is not None:
                text += ", " + _fmt_max(self.max_abs, self.max_time, self.max_index, self.channel)
            return span + text
        return span + f"{self.count}{of} time samples only in {'b' if self.kind == 'sample-added' else 'a'}"


def _max_key(d: Difference) -> float:
    m = (d.stats or {}).get("max_abs")
    return -1.0 if m is None else float(m)


def group_samples(diffs: Sequence[Difference], *, min_run: int = 2) -> list[Difference | SampleRun]:
    """``diffs`` with each run of at least ``min_run`` consecutive time-sample differences of one attribute
    and one kind folded into a :class:`SampleRun`; shorter runs and other differences stay as they are."""
    out: list[Difference | SampleRun] = []
    run: list[Difference] = []

    def flush():
        if len(run) >= min_run:
            out.append(_run(run))
        else:
            out.extend(run)
        run.clear()

    for d in diffs:
        if d.kind in SAMPLE_KINDS and run:
            last = run[-1]
            pos, last_pos = (d.stats or {}).get("sample_index"), (last.stats or {}).get("sample_index")
            if (d.path == last.path and d.kind == last.kind and pos is not None and last_pos is not None
                    and pos == last_pos + 1):
                run.append(d)
                continue
        flush()
        if d.kind in SAMPLE_KINDS:
            run.append(d)
        else:
            out.append(d)
    flush()
    return out


def _run(run: list[Difference]) -> SampleRun:
    best = max(run, key=_max_key)
    stats = best.stats or {}
    has_max = stats.get("max_abs") is not None
    return SampleRun(run[0].path, run[0].kind, len(run), (run[0].stats or {}).get("samples_total"),
                     run[0].time, run[-1].time,
                     stats.get("max_abs") if has_max else None, best.time if has_max else None,
                     tuple(stats.get("index", ())) if has_max else None, stats.get("channel") if has_max else None)


def summarize(diffs: Iterable[Difference]) -> list[SummaryRecord]:
    """One record per attribute with differing time samples and one per other difference (property
    additions/removals of one prim grouped into one record), in the order of ``diffs``."""
    order: list[tuple[str, str]] = []
    groups: dict[tuple[str, str], list[Difference]] = {}
    for d in diffs:
        if d.kind in SAMPLE_KINDS:
            key = (d.path, "samples")
        elif d.kind in ("property-added", "property-removed"):
            key = (_split(d.path)[0], d.kind)
        else:
            key = (d.path, f"{d.kind}\0{len(order)}")  # every other difference is its own record
        if key not in groups:
            groups[key] = []
            order.append(key)
        groups[key].append(d)
    return [_record(key, groups[key]) for key in order]


def _record(key: tuple[str, str], items: list[Difference]) -> SummaryRecord:
    path, kind = key
    if kind == "samples":
        counts = {k: sum(1 for d in items if d.kind == k) for k in SAMPLE_KINDS}
        values = [d for d in items if d.kind == "sample-value" and (d.stats or {}).get("max_abs") is not None]
        best = max(values, key=_max_key) if values else None
        totals = [(d.stats or {}).get("samples_total") for d in items]
        total = max((t for t in totals if t is not None), default=None)
        stats = best.stats if best is not None else {}
        return SummaryRecord(
            path, "samples", len(items), samples_total=total, samples_differ=len(items),
            samples_value=counts["sample-value"], samples_added=counts["sample-added"],
            samples_removed=counts["sample-removed"], first_time=min(d.time for d in items),
            last_time=max(d.time for d in items),
            max_abs=stats.get("max_abs") if best else None, max_time=best.time if best else None,
            max_index=tuple(stats.get("index", ())) if best else None,
            channel=stats.get("channel") if best else None)
    kind = kind.split("\0")[0]
    if kind in ("property-added", "property-removed") and len(items) > 1:
        names = ", ".join(_split(d.path)[1] or d.path for d in items)
        where = "b" if kind == "property-added" else "a"
        return SummaryRecord(path, kind, len(items), f"{len(items)} properties only in {where}: {names}")
    d = items[0]
    stats = d.stats or {}
    has_max = stats.get("max_abs") is not None
    return SummaryRecord(d.path, d.kind, 1, d.message,
                         max_abs=stats.get("max_abs") if has_max else None,
                         max_index=tuple(stats.get("index", ())) if has_max else None,
                         channel=stats.get("channel") if has_max else None)


# --------------------------------------------------------------------------------------------- JSON
def _json_float(x: float):
    x = float(x)
    if math.isfinite(x):
        return x
    return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")


def json_value(value):
    """A USD value as JSON: numbers as numbers, numeric vectors/matrices/arrays as (nested) lists, token
    and string arrays as lists of strings, None as null, anything else as its text. NaN and infinities,
    which JSON lacks, become the strings ``"nan"``, ``"inf"``, ``"-inf"``."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, float, np.number)) and not isinstance(value, np.bool_):
        return _json_float(value) if isinstance(value, (float, np.floating)) else int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    arr = numeric(value)
    if arr is not None:
        if arr.dtype.kind == "f":
            return _json_floats(arr.astype(np.float64).tolist())
        return arr.tolist()
    if isinstance(value, dict) or hasattr(value, "items"):
        try:
            return {str(k): json_value(v) for k, v in value.items()}
        except Exception:  # noqa: BLE001 - fall back to the text below
            pass
    if isinstance(value, (list, tuple)) or type(value).__name__.endswith("Array"):
        try:
            return [json_value(v) for v in value]
        except TypeError:
            pass
    if hasattr(value, "path") and type(value).__name__ == "AssetPath":
        return value.path
    return str(value)


def _json_floats(x):
    if isinstance(x, list):
        return [_json_floats(v) for v in x]
    return _json_float(x)


def difference_record(d: Difference) -> dict:
    """One difference as a JSON-ready record (schema in the README: path, prim, attribute, time, kind,
    message, a, b, and for numeric values max_abs, max_index, values_differ, values_total, channel; for
    time samples samples_total)."""
    prim, attr = _split(d.path)
    out = {"path": d.path, "prim": prim, "attribute": attr, "time": d.time, "kind": d.kind,
           "message": d.message, "a": json_value(d.a), "b": json_value(d.b)}
    stats = d.stats or {}
    if stats.get("max_abs") is not None:
        out.update(max_abs=_json_float(stats["max_abs"]), max_index=list(stats.get("index", ())),
                   values_differ=stats.get("values_differ"), values_total=stats.get("values_total"),
                   channel=stats.get("channel"))
    if "samples_total" in stats:
        out["samples_total"] = stats["samples_total"]
    return out
