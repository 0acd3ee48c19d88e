"""
The one base error of para2body_ros.

Every exception the package raises on purpose derives from :class:`Para2BodyError`, so a caller
can catch them all in one clause. A class keeps the built-in base its callers have caught until
now as well (``ValueError`` for a refused value, ``RuntimeError`` for a failed service), as
rclpy's ``ParameterException`` tree and mcap's ``McapError`` tree do. Standard library only: the
physics core, the studies, the recorder and the nodes all import it.
"""


class Para2BodyError(Exception):
    """Base class of every error that para2body_ros raises on purpose."""
