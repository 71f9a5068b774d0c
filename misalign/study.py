"""Strap displacement and forces of wrist-exoskeleton designs along a recorded wrist
motion: ``python -m misalign.study --help``.

The command's body is ``misalign.cli._study``; this module is its stable name."""

from misalign.cli import _study as _command

main = _command.main


def __getattr__(name: str):
    return getattr(_command, name)


if __name__ == "__main__":
    raise SystemExit(main())
