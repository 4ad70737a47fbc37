"""Measuring, comparing, plotting and benchmarking solutions; the command-line interface.

The layer above :mod:`formulations`: nothing below imports from here (the exact-model
metrics the formulations are judged by live in :mod:`problems.metrics`).
"""
