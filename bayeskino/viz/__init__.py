"""The paper's figures as functions of containers (matplotlib only; never imported by a stage).

Import the submodule you need, e.g. ``from bayeskino.viz.demos import plot_demos``.
"""
