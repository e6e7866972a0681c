"""Error messages from other libraries, made fit for one line: their text
(``one_line``), and the lines their C code prints itself
(``native_stderr_silenced``)."""

from __future__ import annotations

import contextlib
import os
import sys
from typing import Iterator


def one_line(error: BaseException) -> str:
    """``error``'s message on one line: every run of whitespace (newlines
    included, as in a YAML parser's report) becomes one space; an empty
    message gives the exception's type name."""
    return " ".join(str(error).split()) or type(error).__name__


@contextlib.contextmanager
def native_stderr_silenced() -> Iterator[None]:
    """While the block runs, what is written to file descriptor 2 is
    discarded: the lines C libraries print beside their verdict (libpng's
    ``IDAT: invalid code``, libtiff's, OpenCV's loaders'), which travrs
    reports itself. It acts on the whole process, so it is for the command
    line's checks of its inputs, made on the main thread before any worker
    starts; library functions never use it."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no descriptor 2 (a detached process)
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
