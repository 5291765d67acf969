"""LeRobot policies of lerobot_gcvrl."""
