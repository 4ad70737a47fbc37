"""Measuring, comparing, plotting and benchmarking solutions; the command-line interface.

Kept import-light on purpose: ``formulations`` imports :mod:`evaluation.metrics`, and the
modules that use ``formulations`` (compare, plots, cli, bench) are imported where needed.
"""
