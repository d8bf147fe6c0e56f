"""Given code of the assignment: the parts of every question that students do not write.

Students read these modules but do not edit them; the grader always runs its own copy. Each loop takes the student's
module as ``module=`` (or the student's function as an explicit callable) and its docstring lists the student
functions it calls with their shapes, so what gets graded is the student's code, not a copy of the reference.

* ``scaffolding.config``: every training setting: ``TrainingConfig`` (Q3), ``TDConfig`` (Q7) and the named presets
  (``default``, ``fast``, ``grader``, ``compare``, ``td``), each with its measured reason.
* ``scaffolding.checks``: input validation shared by the student files (clear errors for bad input).
* ``scaffolding.networks``: the critic's network plumbing (one-hot inputs, MLPs, ``CriticBase``).
* ``scaffolding.training``: ``train_critic``, the loop of Q3.
* ``scaffolding.loops``: the outer loops of Q4 (exact policy iteration, the data-driven loop), dataset merging and
  goal-conditioned tables.
* ``scaffolding.geometry``: Q5's waypoints and coordinate-greedy steps.
* ``scaffolding.td``: Q7's input checks, the TD and successor-representation loops and the count baseline.

Layers: ``scaffolding`` imports ``gridworlds`` (the exact truth among it) and nothing above it.
"""
