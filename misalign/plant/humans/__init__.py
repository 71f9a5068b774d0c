"""The registry of human wrist models a study runs the designs against (``--human``).

One file per model; each is an SDF in ``models/`` plus a small class (``base.HumanModel``).
"""

from __future__ import annotations

from misalign.plant.humans.base import HumanModel
from misalign.plant.humans.fixed_pivot import FixedPivotHuman
from misalign.plant.humans.two_row import TwoRowHuman
from misalign.plant.humans.yu_xu import YuXuHuman
from misalign.util._errors import InputError

HUMANS = {human.name: human for human in (YuXuHuman(), TwoRowHuman(), FixedPivotHuman())}
DEFAULT_HUMAN = "yu_xu"


def human_by_name(name) -> HumanModel:
    try:
        return HUMANS[name]
    except KeyError:
        raise InputError(f"unknown human model {name!r} (known: {', '.join(HUMANS)})") from None


__all__ = ["HUMANS", "DEFAULT_HUMAN", "HumanModel", "human_by_name"]
