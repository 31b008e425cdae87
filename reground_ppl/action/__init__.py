"""The action stage: a simulated Panda arm (pybullet physics, pinocchio kinematics) that picks up
anchored objects by friction and puts them down where the grounding says."""

from .arm import ArmKinematics, IKResult, top_down
from .grasp import Footprint, Grasp, footprint_of, plan_grasp
from .place import Disc, free_spot
from .robot import ActionResult, ArmConfig, Robot

__all__ = ["Robot", "ActionResult", "ArmConfig", "ArmKinematics", "IKResult", "top_down", "Footprint", "Grasp",
           "footprint_of", "plan_grasp", "Disc", "free_spot"]
