"""misalign: how far the straps of a wrist exoskeleton slide, and how hard they push,
when its joint axes stay fixed while the human wrist's rotation centre moves.

The data flow, one stage per module: ``protocol``/``trajectory`` (wrist angles over
time) -> ``wrist`` and ``d2`` (Yu & Xu's improved wrist model) -> ``plant`` (Drake
models of the human and the exoskeleton designs) -> ``evaluation`` (kinematic,
quasi-static, dynamic) -> ``metrics`` -> ``report`` / ``view``.
"""

__version__ = "0.1.0"
