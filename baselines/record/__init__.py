"""``cobot record`` and ``cobot replay``: episodes as ROS 2 bags (MCAP) and Rerun recordings."""
