"""
Analysis of recorded runs from the log alone (no ROS, no physics core).

:mod:`.analyze` (summary, JSON, CSV) and :mod:`.plots` (PNG plots; matplotlib imported only when
plotting).
"""
