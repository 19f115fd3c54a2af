"""Robustness sweeps: trees run over the same varied, disturbed episodes (``btuf sweep``,
``btuf run --vary``): the variation, the results file, the report and its picture, and
the executors (worker processes, Ray)."""
