"""
Studies over many configurations, on the physics core alone (no ROS).

:mod:`.scans` (parameter grids and params files), :mod:`.sweep`, :mod:`.figures` (the report's
figures) and :mod:`.optimize` (opening time of least altitude loss).
"""
