"""The one-line progress bar of long flights (stderr, redrawn in place)."""

import sys


def show(t: float, total: float, note: str = "", end: str = "") -> None:
    """``[####    ]  t/total s sim`` plus ``note``; ``end="\\n"`` closes the line."""
    frac = min(t / total, 1.0)
    sys.stderr.write(f"\r  [{'#' * int(30 * frac):<30}] {t:6.1f}/{total:.0f} s sim{note}{end}")
    sys.stderr.flush()
