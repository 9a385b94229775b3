"""Certified force-closure grasp synthesis by sequential semidefinite programming.

Implements Dai, Majumdar and Tedrake, "Synthesis and Optimization of Force Closure
Grasps via Sequential Semidefinite Programming" (2015).

Layers, each knowing nothing of those above it:
``bmi`` (bilinear programs, rank relaxation, Algorithm 1) -> ``grasp`` (friction cones,
contact geometry, kinematics, Q1) -> ``planner`` (problem/result dataclasses, plan())
-> adapters (``cli``, ``node``).
"""
