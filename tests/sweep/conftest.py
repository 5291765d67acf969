from tests.online.conftest import tiny_door_dataset  # noqa: F401  (a tiny real LeRobotDataset of door episodes)
