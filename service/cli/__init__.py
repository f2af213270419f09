"""The ``upright360`` command line: serve, rotate, batch (in-process or against a server),
video (levelling a 360 video, in-process or against a server), the evaluation, synthetic data
and training commands.

The top layer: may import everything, and the ``training`` package when a training command runs.
"""
