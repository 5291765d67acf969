"""Demonstrations as LeRobotDatasets: recording from the MPPI expert, dataset card, hub push, importers."""
