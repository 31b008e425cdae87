"""A bottle's collision model narrows to its neck (issue 10: table 106's only descent to a ball
beside a 26 cm bottle was refused, the elbow passing the full cylinder's rim at the bottle's top)."""

import numpy as np

from reground_ppl.action.motion import CollisionChecker, Obstacle
from reground_ppl.action.robot import ArmConfig, _quaternion
from reground_ppl.perception.sim import p


def _checker() -> CollisionChecker:
    cfg = ArmConfig()
    from reground_ppl.action.arm import ArmKinematics

    kin = ArmKinematics(cfg.base_position, cfg.base_yaw, cfg.inverted, np.array(cfg.comfort))
    return CollisionChecker(cfg.base_position, _quaternion(kin.base.rotation))


def test_a_necked_obstacle_is_a_full_cylinder_below_its_neck_and_a_narrow_one_above():
    checker = _checker()
    try:
        checker.set_obstacles([Obstacle(0.2, 0.1, 0.04, 0.26, neck=(0.18, 0.02)), Obstacle(0.5, -0.2, 0.03, 0.1)])
        assert len(checker.obstacles) == 3  # body, neck, and the plain cylinder
        boxes = [p.getAABB(b, physicsClientId=checker.client) for b in checker.obstacles]
        (lo0, hi0), (lo1, hi1), (lo2, hi2) = boxes
        assert np.allclose([lo0[2], hi0[2]], [0.0, 0.18], atol=1e-3) and np.isclose(hi0[0] - lo0[0], 0.08, atol=2e-3)
        assert np.allclose([lo1[2], hi1[2]], [0.18, 0.26], atol=1e-3) and np.isclose(hi1[0] - lo1[0], 0.04, atol=2e-3)
        assert np.allclose([lo2[2], hi2[2]], [0.0, 0.1], atol=1e-3)
        checker.set_obstacles([Obstacle(0.2, 0.1, 0.04, 0.26)])  # replaced, not added to
        assert len(checker.obstacles) == 1
    finally:
        checker.close()


def test_table_106_the_ball_beside_a_tall_bottle_is_picked_and_put_behind_the_bowl():
    from reground_ppl.loop.bench import rollout

    (row,) = rollout(106, ("oracle",))
    assert row["instructions"] == "put the ball behind the bowl"
    assert row["success"], row
