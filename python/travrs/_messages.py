"""Error messages from other libraries, made fit for one line."""

from __future__ import annotations


def one_line(error: BaseException) -> str:
    """``error``'s message on one line: every run of whitespace (newlines
    included, as in a YAML parser's report) becomes one space; an empty
    message gives the exception's type name."""
    return " ".join(str(error).split()) or type(error).__name__
