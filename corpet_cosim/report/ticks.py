"""Tick labels of the figures' log axes as plain text (imported with matplotlib, by
:mod:`corpet_cosim.report.figures` only when it draws)."""

from __future__ import annotations

import re
from typing import Any

from matplotlib.ticker import LogFormatterSciNotation

_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")
_POWER = re.compile(r"\^\{(-?\d+)\}")


def plain(label: str) -> str:
    """A label of matplotlib's log formatter (``$\\mathdefault{2\\times10^{-3}}$``) as
    plain text (``2×10⁻³``); anything else unchanged."""
    if not (label.startswith("$\\mathdefault{") and label.endswith("}$")):
        return label
    body = label[len("$\\mathdefault{") : -len("}$")].replace("\\times", "×")
    if "^{" in body and not _POWER.search(body):
        return label  # a fractional exponent (a base that is not 10): leave it to mathtext
    body = _POWER.sub(lambda m: m.group(1).translate(_SUPERSCRIPT), body)
    return body.replace("-", "−")


class PowerLabels(LogFormatterSciNotation):
    """matplotlib's log-axis labels — the same ticks labelled, the same numbers — written
    with Unicode superscripts instead of mathtext, whose parsing and layout were ≈ 5 % of
    the drawing time of the paper scenario's figures."""

    def __call__(self, x: float, pos: int | None = None) -> str:
        return plain(super().__call__(x, pos))


def plain_log_labels(fig: Any) -> None:
    """Give every log axis of ``fig`` :class:`PowerLabels` (major and minor ticks), with the
    settings of the formatters it replaces."""
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            if axis.get_scale() != "log":
                continue
            base = axis.get_transform().base
            for fmt, setter in (
                (axis.get_major_formatter(), axis.set_major_formatter),
                (axis.get_minor_formatter(), axis.set_minor_formatter),
            ):
                if type(fmt) is LogFormatterSciNotation:  # matplotlib's default; a chosen one stays
                    setter(
                        PowerLabels(
                            base=base, labelOnlyBase=fmt.labelOnlyBase, minor_thresholds=fmt.minor_thresholds
                        )
                    )
