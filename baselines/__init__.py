"""Baselines for quadmanip: SB3 training, fixed-seed evaluation of learned policies against the
analytic DOB controller and FMRLC, and the paper's DOB-vs-FMRLC reproduction.

Entry points: ``python -m baselines.train``, ``python -m baselines.evaluate``,
``python -m baselines.paper``.
"""
