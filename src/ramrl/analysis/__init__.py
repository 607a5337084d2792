"""Aggregation of results and plots (matplotlib is imported only in this package).

:mod:`ramrl.analysis.maze_plot` draws grid-world layouts like the paper's Figure 3.
"""
