"""The root of the library's bad-input errors.

An ``InputError`` says the user's input is wrong (a file, a row, a field, a flag) and
names it: the commands print it as one line and exit with status 2. Every other
exception is a defect of misalign and is reported as one (exit status 1, with the
traceback kept). It is a ``ValueError`` so that code catching bad values keeps working.
"""


class InputError(ValueError):
    """Bad input; the message names the file, row or field."""


# A one-line report echoes at most this much of a message: a value pasted whole into it
# (a 20 MB cell, say) is cut, with its length said.
MAX_LINE_CHARS = 500


def one_line(error: BaseException) -> str:
    """The first line of an error's message (its type's name when it has none), cut at
    ``MAX_LINE_CHARS``: what a one-line report prints."""
    text = str(error)
    line = text.splitlines()[0] if text.strip() else type(error).__name__
    if len(line) > MAX_LINE_CHARS:
        line = f"{line[:MAX_LINE_CHARS]}... (cut: {len(line)} characters)"
    return line
