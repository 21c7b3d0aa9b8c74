"""torchladar's messages (the plan, the link budget, the report, warnings) are records of the
``logging.getLogger("torchladar")`` logger at INFO (warnings at WARNING), never ``print``.

* Under the Hydra application (``python -m torchladar``) Hydra's job logging shows them: the
  option ``hydra/job_logging=torchladar`` (``torchladar/conf/hydra/job_logging/torchladar.yaml``)
  writes the message alone to the console (:class:`ConsoleFormatter`) and, with a timestamp, to
  the run directory's ``app.log``. ``hydra.verbose=torchladar`` adds the DEBUG records,
  ``hydra.job_logging.root.level=WARNING`` keeps only the warnings.
* A library user who configured no logging still sees them on stdout while
  :func:`torchladar.app.run` runs (:func:`console_unless_configured`); one who did (``logging.basicConfig``,
  a notebook's handler) gets them through those handlers only, once, at the levels set there.
"""

from __future__ import annotations

import contextlib
import logging
import sys
from typing import Iterator

log = logging.getLogger("torchladar")


class ConsoleFormatter(logging.Formatter):
    """The message alone for INFO records; ``LEVEL: message`` for the others (a warning stands out)."""

    def __init__(self, fmt: str | None = "%(message)s", datefmt: str | None = None) -> None:
        super().__init__(fmt, datefmt)

    def format(self, record: logging.LogRecord) -> str:
        text = super().format(record)
        return text if record.levelno == logging.INFO else f"{record.levelname}: {text}"


@contextlib.contextmanager
def console_unless_configured(logger: logging.Logger = log) -> Iterator[None]:
    """While it lasts, ``logger``'s INFO records and above go to stdout (:class:`ConsoleFormatter`)
    if no handler of the logging hierarchy would receive them (a script that set up no logging);
    otherwise nothing changes, so no line is shown twice."""
    if logger.hasHandlers():
        yield
        return
    handler = logging.StreamHandler(sys.stdout)
    handler.setFormatter(ConsoleFormatter())
    level = logger.level
    logger.addHandler(handler)
    if logger.getEffectiveLevel() > logging.INFO:
        logger.setLevel(logging.INFO)
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
