"""Seeing the motion: the 3-D scene of a run, its interactive viewer, animation, HTML report."""
