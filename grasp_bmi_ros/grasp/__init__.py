"""Grasp layer: friction cones, contact geometry, robot kinematics and the Q1 metric."""
