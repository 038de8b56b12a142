"""The figures' log-axis tick labels as plain text (corpet_cosim/report/ticks.py)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pytest

from corpet_cosim.report.ticks import PowerLabels, plain, plain_log_labels


@pytest.mark.parametrize(
    ("mathtext", "text"),
    [
        (r"$\mathdefault{10^{-3}}$", "10⁻³"),
        (r"$\mathdefault{10^{12}}$", "10¹²"),
        (r"$\mathdefault{2\times10^{0}}$", "2×10⁰"),
        (r"$\mathdefault{-10^{-4}}$", "−10⁻⁴"),
        (r"$\mathdefault{1}$", "1"),
        (r"$\mathdefault{0.5}$", "0.5"),
        ("", ""),
        ("f1", "f1"),
        (r"$\mathdefault{2^{1.50}}$", r"$\mathdefault{2^{1.50}}$"),  # left to mathtext
    ],
)
def test_plain_writes_powers_with_superscripts(mathtext, text):
    assert plain(mathtext) == text


def _labels(fig, axis):
    """The labels of the major ticks within the view (matplotlib keeps a tick beyond each end)."""
    fig.canvas.draw()
    low, high = axis.get_view_interval()
    ticks = zip(axis.get_majorticklocs(), axis.get_ticklabels(), strict=True)
    return [label.get_text() for loc, label in ticks if low * (1 - 1e-9) <= loc <= high * (1 + 1e-9)]


def test_a_log_axis_labels_its_decades_in_plain_text():
    fig, ax = plt.subplots(dpi=100)
    ax.semilogy([0.0, 1.0], [1e-3, 1e2])
    ax.set_ylim(1e-3, 1e2)
    plain_log_labels(fig)
    assert isinstance(ax.yaxis.get_major_formatter(), PowerLabels)
    assert _labels(fig, ax.yaxis) == ["10⁻³", "10⁻²", "10⁻¹", "10⁰", "10¹", "10²"]
    plt.close(fig)


def test_the_same_ticks_are_labelled_as_with_matplotlibs_formatter():
    """Less than a decade: matplotlib labels some minor ticks (2×10⁰, 3×10⁰, ...); the plain
    labels are those, rewritten, and no others."""
    labels = {}
    for name in ("mathtext", "plain"):
        fig, ax = plt.subplots(dpi=100)
        ax.semilogx([1.5, 8.0], [0.0, 1.0])
        ax.set_xlim(1.5, 8.0)
        if name == "plain":
            plain_log_labels(fig)
        fig.canvas.draw()
        labels[name] = [t.get_text() for t in ax.xaxis.get_ticklabels(minor=True)]
        plt.close(fig)
    assert labels["plain"] == [plain(m) for m in labels["mathtext"]]
    assert [x for x in labels["plain"] if x] == ["2×10⁰", "3×10⁰", "4×10⁰", "6×10⁰"]


def test_a_formatter_chosen_for_an_axis_is_kept():
    from matplotlib.ticker import LogFormatter

    fig, ax = plt.subplots()
    ax.set_yscale("log")
    chosen = LogFormatter()
    ax.yaxis.set_major_formatter(chosen)
    plain_log_labels(fig)
    assert ax.yaxis.get_major_formatter() is chosen
    assert isinstance(ax.yaxis.get_minor_formatter(), PowerLabels)
    plt.close(fig)
