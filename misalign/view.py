"""The 3D viewer of a study in a browser (viser): ``python -m misalign.view --help``.

The command's body is ``misalign.cli._view``; this module is its stable name."""

from misalign.cli import _view as _command

main = _command.main


def __getattr__(name: str):
    return getattr(_command, name)


if __name__ == "__main__":
    raise SystemExit(main())
