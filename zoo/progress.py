"""Progress bars that read well in a terminal and in a log file.

In a terminal, tqdm redraws its bar in place. Written to a file (a background run's log),
every redraw would add a carriage-return segment, thousands per dataset; there the bar is
plain ASCII and redrawn at most every 30 seconds, so a log holds a few readable updates.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from typing import Any

from tqdm.auto import tqdm

__all__ = ["progress"]

LOG_INTERVAL = 30.0  # seconds between updates when stderr is not a terminal


def progress(iterable: Iterable[Any] | None = None, **kwargs: Any) -> tqdm:
    """``tqdm(iterable, **kwargs)``, quieter when stderr is not a terminal (see the module)."""
    if not sys.stderr.isatty():
        kwargs = {"mininterval": LOG_INTERVAL, "maxinterval": LOG_INTERVAL, "ascii": True,
                  **kwargs}
    return tqdm(iterable, **kwargs)
