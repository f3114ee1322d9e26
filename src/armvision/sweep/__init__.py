"""Sweeps: every task over many seeds (and, later, conditions) on Ray, with their spread.

A *unit* is one task run with one seed under one condition; it reports the metrics of
every method (``ours``, ``seed``) the task computes from the same frames.
:mod:`~armvision.sweep.plan` names the units and keeps finished ones on disk (what makes a
sweep resumable), :mod:`~armvision.sweep.stats` turns them into means and intervals over
seeds, and :mod:`~armvision.sweep.cluster` runs them on Ray: the one module that imports
``ray``, and only inside its functions, so armvision works without the ``cluster`` extra.
"""
