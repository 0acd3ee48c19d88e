"""Shared helpers of the para2body_ros tests (imported as ``helpers``)."""
