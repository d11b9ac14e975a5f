"""Input and output: logs (ROS 1, ROS 2, MCAP), trajectory files, images, results."""
