"""misalign: how far the straps of a wrist exoskeleton slide, and how hard they push,
when its joint axes stay fixed while the human wrist's rotation centre moves.

The data flow, one stage per module:

* wrist angles over time: ``protocol`` (the paper's protocol, synthetic),
  ``trajectory`` (recordings), ``cohort`` (synthetic subjects with known truth);
* the wrist model: ``wrist`` (Yu & Xu's DH chain, exact IK), ``d2`` (where the
  rotation centre sits; fitting), ``motion`` (joint values and rates along a trajectory);
* the plant: ``plant`` (Drake MultibodyPlant from ``models/``), ``designs`` (the registry
  of exoskeleton designs);
* evaluation: ``evaluation`` (kinematic level, Drake per-sample oracle),
  ``quasistatic``, ``simulation`` (dynamic level), with ``kernels`` (compiled loops);
* ``metrics``; then ``report`` (files) and ``view`` / ``scene`` / ``browser`` (viser).

Commands: ``python -m misalign.study``, ``python -m misalign.fit``,
``python -m misalign.view``, ``python -m misalign.trajectory``.
"""

__version__ = "0.1.0"
