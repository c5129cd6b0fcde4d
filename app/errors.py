"""The one place worker and engine errors reach the user."""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass

log = logging.getLogger("upg.app")


@dataclass(frozen=True)
class ErrorReport:
    message: str
    detail: str = ""


class ErrorLog:
    """Bounded history of errors shown to the user (the latest is in the status bar)."""

    def __init__(self, maxlen: int = 200):
        self.entries: deque[ErrorReport] = deque(maxlen=maxlen)

    def add(self, message: str, detail: str = "") -> ErrorReport:
        report = ErrorReport(message, detail)
        self.entries.append(report)
        log.error("%s\n%s", message, detail)
        return report
