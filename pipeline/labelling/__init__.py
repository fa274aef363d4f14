"""Labelling: URDF files and meshes, the robot's kinematics and geometry, exact self-collision checking (FCL, and
compiled Pinocchio + coal), idle joints, the labelled dataset and its splits."""
