"""Fit a d2 law to recorded wrist poses: ``python -m misalign.fit --help``.

The command's body is ``misalign.cli._fit``; this module is its stable name."""

from misalign.cli import _fit as _command

main = _command.main


def __getattr__(name: str):
    return getattr(_command, name)


if __name__ == "__main__":
    raise SystemExit(main())
