"""Recording (rosbag2 MCAP) and review of tspfl runs."""
