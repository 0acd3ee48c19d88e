"""Two-body parachute-cargo airdrop simulator for ROS 2."""
