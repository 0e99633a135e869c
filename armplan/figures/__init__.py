"""The classic report's figures 1–18: computed from the planners, drawn with matplotlib.

:mod:`figures.data` computes what each figure shows; :mod:`figures.drawing` draws and writes
them (``armplan figures``).
"""
