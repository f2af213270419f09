"""Measuring the product: data sets and their fixed splits, tilted poses, capture conditions,
the upright and depth evaluations and their figures.

May import ``service.pipeline`` and below, and ``service.synthetic``; never the API or the CLI.
"""
