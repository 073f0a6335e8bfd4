"""Inverse kinematics: batched weighted marker least squares over whole trials."""

from .run import IKResult, inverse_kinematics, write_ik_outputs, write_marker_errors
from .setup import CoordinateTask, IKSetup, TaskSet, read_ik_setup, read_task_set

__all__ = ["inverse_kinematics", "IKResult", "write_ik_outputs", "write_marker_errors", "read_ik_setup", "read_task_set", "IKSetup", "TaskSet", "CoordinateTask"]
