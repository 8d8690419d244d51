"""Geometry: image moments, depth sampling, the pinhole model, rigid transforms, measurement."""

from p2ag.geometry.camera import backproject, depth_to_points, project
from p2ag.geometry.transforms import apply_transform, compose, invert_transform, look_at, make_transform

__all__ = ["backproject", "project", "depth_to_points", "apply_transform", "compose", "invert_transform", "look_at", "make_transform"]
