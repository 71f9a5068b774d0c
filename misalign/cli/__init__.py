"""The commands: argument definitions with help in physical terms, the one-line error
policy, and the bodies of ``python -m misalign.study``, ``misalign.view`` and
``misalign.fit`` (whose stable names are the thin modules ``misalign.study`` etc.).

Nothing here is library: no other layer imports this one, and it exports no names.
"""

__all__: list[str] = []
