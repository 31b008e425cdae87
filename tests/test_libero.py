"""LIBERO behind the world interface: the camera model from MuJoCo, perception's positions against
MuJoCo's truth, one real episode judged by the environment's own goal check, determinism, and the
benchmark's bad requests (one ``error:`` line, exit 2)."""

import numpy as np
import pytest

from reground_ppl.cli import main


@pytest.fixture
def spatial8():
    """libero_spatial task 8 ("… the black bowl next to the plate …"), the loop's cached world.

    Fetched for each test: the cache keeps one environment at a time, so an episode of another
    task in between closes this one and the next test gets it built again."""
    from reground_ppl.loop.libero import _world

    return _world("libero_spatial", 8)


def test_worlds_conform_to_the_interface(spatial8):
    from reground_ppl.action import Robot
    from reground_ppl.action.interface import Manipulator
    from reground_ppl.action.libero import LiberoArm
    from reground_ppl.loop.loop import arm_config
    from reground_ppl.perception.sim import World as TableWorld
    from reground_ppl.perception.world import World

    assert isinstance(spatial8, World)
    assert isinstance(LiberoArm(spatial8), Manipulator)
    with TableWorld() as table:
        robot = Robot(table, arm_config())
        try:
            assert isinstance(table, World) and isinstance(robot, Manipulator)
        finally:
            robot.close()


def test_camera_from_the_model_backprojects_onto_the_objects(spatial8):
    """Depth → metric, intrinsics and pose from MuJoCo: each object's truth-masked pixels back-project
    to points whose top is the object's box top (±6 mm) and whose box contains the projected centre."""
    from reground_ppl.action.libero import LiberoArm

    spatial8.reset(0)
    LiberoArm(spatial8).park()
    frame = spatial8.render()
    pts = frame.camera.backproject(frame.depth.astype(np.float64))
    seen = 0
    for k, o in enumerate(frame.objects):
        m = frame.truth == k
        if m.sum() < 50:
            continue
        seen += 1
        lo, hi = spatial8.aabb(o.id)
        assert abs(np.percentile(pts[m][:, 2], 99) - hi[2]) < 0.006, o.id
        u, v = frame.camera.project(np.asarray([o.position]))[0]
        rows, cols = np.nonzero(m)
        assert cols.min() - 2 <= u <= cols.max() + 2 and rows.min() - 2 <= v <= rows.max() + 2, o.id
    assert seen >= 5


def test_perceived_positions_against_mujoco(spatial8):
    """Segmentation of the agentview RGB-D alone (the render's mask only judges) against MuJoCo's box
    centres on the table, init states 0-2, 15 movable objects (in init 0 a bowl stands beside the
    ramekin, one colour, touching it in the image). Measured: all 15 found as one percept, all
    within 1.5 cm (median 4.8 mm, at most 6.3 mm)."""
    from reground_ppl.action.libero import LiberoArm
    from reground_ppl.perception.attributes import geometry
    from reground_ppl.perception.libero import LIBERO_WORKSPACE
    from reground_ppl.perception.stacked import segment_stacked

    errors, missed = [], 0
    for init in range(3):
        spatial8.reset(init)
        LiberoArm(spatial8).park()
        f = spatial8.render()
        percepts, _, _ = segment_stacked(f.rgb, f.depth, f.camera, LIBERO_WORKSPACE, seed=init)
        for k, o in enumerate(f.objects):
            if o.category in ("cabinet", "stove"):
                continue
            own = [pc for pc in percepts if (f.truth[pc.mask] == k).sum() >= 0.8 * pc.area
                   and (f.truth[pc.mask] == k).sum() >= 0.5 * (f.truth == k).sum()]
            if not own:
                missed += 1
                continue
            p = geometry(own[0].points).position
            errors.append(float(np.hypot(p[0] - o.position[0], p[1] - o.position[1])))
    errors = np.asarray(errors)
    assert missed == 0
    assert np.median(errors) < 0.006
    assert np.all(errors < 0.015), errors.round(3).tolist()


def test_one_episode_end_to_end_by_the_environments_check():
    """libero_goal task 8, init state 0, "put the bowl on the plate": perceive → parse → posterior →
    pick the bowl by its rim → place it on the plate, through LIBERO's controller within the suite's
    300 steps; success is the environment's ``_check_success`` over the BDDL goal. The same
    (suite, task, init, condition) gives the same row."""
    from reground_ppl.loop.libero import episode

    row = episode("libero_goal", 8, 0, "oracle")
    assert row["success"], row
    assert row["stage"] is None and row["steps"] <= 300 and row["success_step"] <= row["steps"]
    assert [a["action"] for a in row["actions"]] == ["pick", "place"]
    again = episode("libero_goal", 8, 0, "oracle")
    timed = ("seconds", "decision_seconds")
    assert {k: v for k, v in again.items() if k not in timed} == {k: v for k, v in row.items() if k not in timed}


@pytest.mark.parametrize("argv,needle", [
    (["--suite", "libero_nope"], "unknown LIBERO suite"),
    (["--suite", "libero_spatial", "--tasks", "10"], "outside 0..9"),
    (["--suite", "libero_spatial", "--tasks", "-1"], "outside 0..9"),
    (["--suite", "libero_spatial", "--tasks", "1,1"], "twice"),
    (["--suite", "libero_spatial", "--tasks", "a"], "task indices"),
    (["--suite", "libero_spatial", "--episodes", "0"], "50 init states"),
    (["--suite", "libero_spatial", "--conditions", "magic"], "magic"),
    (["--suite", "libero_spatial", "--workers", "0"], "--workers"),
])
def test_bad_requests_are_one_error_line(argv, needle, capsys):
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(["bench", "libero", *argv]))
    assert exc.value.code == 2
    out, err = capsys.readouterr()
    assert out == "" and err.startswith("error:") and needle in err and err.count("\n") == 1


def test_a_suite_whose_asset_is_not_installed_is_one_error_line(tmp_path, capsys):
    """LIBERO-PRO 0.1.1's _with_red_box suites name custom_objects/red_box/red_box.xml, which its
    asset packages do not ship: one error line naming the file, exit 2, nothing written."""
    out_dir = tmp_path / "run"
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(["bench", "libero", "--suite", "libero_spatial_with_red_box", "--tasks", "0",
                               "--episodes", "1", "--conditions", "full", "--workers", "1", "--out", str(out_dir)]))
    assert exc.value.code == 2
    out, err = capsys.readouterr()
    # robosuite's own import warnings ("No private macro file") may come first on a fresh process
    ours = [line for line in err.splitlines() if not line.startswith("[robosuite WARNING]")]
    assert out == "" and len(ours) == 1 and "Traceback" not in err
    assert ours[0].startswith("error: libero_spatial_with_red_box task 0 cannot be built") and "red_box.xml" in ours[0]
    assert not out_dir.exists()


def test_waist_cut_splits_a_bowl_resting_in_a_ramekin_not_a_bottle():
    """An outline that narrows to a third and widens again (a bowl's foot in a ramekin of its
    colour) is cut at the waist; a bottle's neck (narrow above, wide below) and a plain box are not."""
    from reground_ppl.perception.stacked import waist_cuts

    def shape(widths):
        img = np.full((len(widths), 40), -1, dtype=np.int32)
        for r, w in enumerate(widths):
            img[r, 20 - w // 2: 20 - w // 2 + w] = 0
        return img

    bowl_on_ramekin = shape([30] * 8 + [20, 8, 4, 20] + [24] * 8)
    labels, n = waist_cuts(bowl_on_ramekin, 1)
    assert n == 2 and (labels[:10] == 0).sum() == (bowl_on_ramekin[:10] == 0).sum() and (labels[11:] == 1).any()
    assert set(np.unique(labels[11:])) <= {-1, 1}
    for widths in ([6] * 6 + [10, 16] + [22] * 12, [20] * 20):  # a bottle, a box
        labels, n = waist_cuts(shape(widths), 1)
        assert n == 1 and (labels == shape(widths)).all()


def test_transits_rise_over_what_stands_ahead_not_behind():
    """The pass height: the hand's underside clears what stands within its reach of the path, the
    held object what stands under its own path; what the motion leaves behind does not count."""
    from reground_ppl.action.libero import CLEARANCE, HAND_BODY, pass_height

    assert pass_height(None, (0, 0), (0.3, 0)) == 0.0
    cabinet = np.array([[0.15, 0.10, 0.23]])  # beside the path, within the hand's reach
    assert pass_height(cabinet, (0, 0), (0.3, 0)) == pytest.approx(0.23 + CLEARANCE - HAND_BODY[2])
    assert pass_height(cabinet, (0, 0), (0.3, 0), hang=0.05, radius=0.04) == pytest.approx(0.23 + CLEARANCE - HAND_BODY[2])
    bottle = np.array([[0.15, 0.0, 0.16]])  # under the held object's path
    assert pass_height(bottle, (0, 0), (0.3, 0), hang=0.05, radius=0.04) == pytest.approx(0.16 + CLEARANCE + 0.05)
    behind = np.array([[-0.05, 0.0, 0.3]])
    assert pass_height(behind, (0, 0), (0.3, 0), hang=0.05, radius=0.04) == 0.0


def test_shipped_libero_classifier_sees_black_bowls(spatial8):
    """The shipped LIBERO model (checksum verified at load) on libero_spatial task 8, init 0: each
    black bowl percept's top category is bowl and its top colour black (the pybullet colour model
    calls them gray), the plate white; the colours come from the LIBERO model, not the pybullet one."""
    import os

    from reground_ppl.action.libero import LiberoArm
    from reground_ppl.loop.libero import LIBERO_MODEL
    from reground_ppl.perception.classifier import default_model, load_classifier
    from reground_ppl.perception.libero import LIBERO_WORKSPACE
    from reground_ppl.perception.pipeline import Perceiver, truth_of
    from reground_ppl.perception.stacked import segment_stacked
    from reground_ppl.resources import models_dir

    model = load_classifier(os.path.join(models_dir(), LIBERO_MODEL))
    spatial8.reset(0)
    LiberoArm(spatial8).park()
    f = spatial8.render()
    seen = {}
    for name, m in (("libero", model), ("pybullet", default_model())):
        perceiver = Perceiver(m, camera=f.camera, workspace=LIBERO_WORKSPACE, segmenter=segment_stacked)
        for ob in perceiver.perceive(f.rgb, f.depth, seed=0):
            k = truth_of(ob.mask, f.truth)
            if k is None or f.objects[k].category not in ("bowl", "plate"):
                continue
            top = m.categories[int(np.argmax(ob.category))]
            seen.setdefault(name, []).append((f.objects[k].category, top, max(ob.colour, key=ob.colour.get)))
    bowls = [s for s in seen["libero"] if s[0] == "bowl"]
    assert bowls and all(top == "bowl" and colour == "black" for _, top, colour in bowls), seen["libero"]
    assert all(colour == "white" for cat, _, colour in seen["libero"] if cat == "plate"), seen["libero"]
    assert not any(colour == "black" for cat, _, colour in seen["pybullet"] if cat == "bowl"), seen["pybullet"]


def test_a_goal_region_is_judged_by_its_object():
    """libero_object's goals name a region (``basket_1_contain_region``): a failure is booked to the
    stage that went wrong once the basket is perceived, not to perception."""
    from types import SimpleNamespace

    from reground_ppl.loop.libero import _region_owner, _stage

    match = {"alphabet_soup_1": "can-1", "basket_1": "basket-1", "basket_10": "basket-2"}
    assert _region_owner("basket_1_contain_region", match) == "basket_1"
    assert _region_owner("basket_10_contain_region", match) == "basket_10"
    assert _region_owner("plate_1", match) == "plate_1"
    assert _region_owner("wooden_cabinet_1_top_region", match) == "wooden_cabinet_1_top_region"
    report = SimpleNamespace(clarification=None, answer=None,
                             grounding={"steps": [{"action": "pick", "target": "can-1"}]},
                             actions=[{"action": "pick", "executed": True}, {"action": "place", "executed": False}])
    assert _stage(report, match, "alphabet_soup_1", "basket_1_contain_region") == "place"
    assert _stage(report, match, "alphabet_soup_1", "wooden_cabinet_1_top_region") == "perception"


def _disc(c, r, n=400, seed=0):
    """``n`` points spread over a disc of radius ``r`` about ``c`` (table x, y)."""
    rng = np.random.default_rng(seed)
    a, u = rng.uniform(0, 2 * np.pi, n), np.sqrt(rng.uniform(0, 1, n))
    return np.stack([c[0] + r * u * np.cos(a), c[1] + r * u * np.sin(a)], axis=1)


def test_side_by_side_footprints_are_not_joined_one_objects_parts_are():
    """Two fragments of one colour touching in the image: a bowl (r 6 cm) and the ramekin 2 cm beyond
    its rim are side by side; a bowl's inside and its near wall (an arc on the rim's circle), or its
    far part and its near rim seen from low (a bowl on the cabinet), are one object; a few pixels
    beyond the rim are not enough to widen the bowl's circle and stay apart."""
    from reground_ppl.perception.stacked import _side_by_side

    bowl, ramekin = _disc((0.30, 0.0), 0.06), _disc((0.30 + 0.06 + 0.02 + 0.045, 0.0), 0.045, seed=1)
    assert _side_by_side(bowl, ramekin, 1.35, 32) and _side_by_side(ramekin, bowl, 1.35, 32)
    t = np.linspace(0.8 * np.pi, 1.2 * np.pi, 60)  # the near wall: an arc on the near side (low x)
    wall = np.stack([0.30 + 0.062 * np.cos(t), 0.062 * np.sin(t)], axis=1)
    assert not _side_by_side(_disc((0.30, 0.0), 0.055), wall, 1.35, 32)  # the rim and the inside within it
    far = _disc((0.33, 0.0), 0.04)  # a bowl seen from low: its far inside, and its near rim 5 cm before
    rim = np.stack([0.28 + 0.02 * np.cos(t - np.pi), 0.05 * np.sin(np.linspace(-1.2, 1.2, 60))], axis=1)
    assert not _side_by_side(far, rim, 1.35, 32)
    speck = np.array([[0.385, 0.0]] * 9)  # 9 pixels 2.5 cm beyond a rim
    assert _side_by_side(bowl, speck, 1.35, 32)


def test_a_bowl_on_the_stove_stands_on_its_burner_not_its_back_panel():
    """The stacking test reads the lower fragment's top under the upper one: the stove's burner
    (2.5 cm) under the bowl, not its back panel (5.5 cm) beside it."""
    from reground_ppl.perception.stacked import _top_under

    bowl = _disc((0.50, 0.13), 0.05)
    burner = _disc((0.50, 0.13), 0.09, seed=2)
    panel = _disc((0.66, 0.15), 0.04, seed=3)
    stove = np.concatenate([burner, panel])
    h = np.concatenate([np.full(len(burner), 0.025), np.full(len(panel), 0.055)])
    assert _top_under(bowl, stove, h) == pytest.approx(0.025)
    assert _top_under(_disc((0.9, 0.9), 0.02), stove, h) == pytest.approx(np.percentile(h, 95))


def test_a_sliver_of_the_near_carton_stays_with_it_not_with_the_can_behind():
    """libero_object task 0, init state 1: the milk carton stands in front of the alphabet soup can
    in the image; slivers of the carton's top, too small to be objects, border both. They join the
    carton (beside them on the table), not the can 22 cm behind: the can's percept is the can's
    pixels, centred within 1.5 cm of MuJoCo's box centre (it was 10 cm off, between the two, and
    the grasp closed on nothing)."""
    from reground_ppl.loop.libero import _world
    from reground_ppl.perception.attributes import geometry
    from reground_ppl.perception.libero import LIBERO_WORKSPACE
    from reground_ppl.perception.pipeline import truth_of
    from reground_ppl.perception.stacked import segment_stacked

    world = _world("libero_object", 0)
    world.reset(1)
    frame = world.render()
    percepts, _, _ = segment_stacked(frame.rgb, frame.depth, frame.camera, LIBERO_WORKSPACE, seed=1)
    ids = [o.id for o in frame.objects]
    soup = ids.index("alphabet_soup_1")
    mine = [pc for pc in percepts if truth_of(pc.mask, frame.truth) == soup]
    assert len(mine) == 1
    pc = mine[0]
    assert (frame.truth[pc.mask] == soup).mean() > 0.95
    truth = np.asarray(frame.objects[soup].position)
    assert np.hypot(*(np.asarray(geometry(pc.points, pc.base, pc.hidden).position[:2]) - truth[:2])) < 0.015


@pytest.mark.slow
@pytest.mark.parametrize("suite,task", [("libero_spatial", 0), ("libero_object", 7)])
def test_episodes_that_perception_and_the_wrist_decide(suite, task):
    """Init state 0, ``oracle``, judged by the environment: libero_spatial task 0 ("the black bowl
    between the plate and the ramekin", the bowl touching the ramekin in the image: one percept
    each) and libero_object task 7 (the milk carried to the basket: the wrist's last joint near its
    limit, no half-turn flip of the held carton on the way down)."""
    from reground_ppl.loop.libero import episode

    row = episode(suite, task, 0, "oracle")
    assert row["success"] and row["stage"] is None, row


def _stack_scene():
    """A synthetic frame's labels and points: a cabinet (0: a 22 cm top over a 30 cm square, its
    front face below), a bowl on its top (1), a bowl beside it on the table (2) and a 1 cm flat
    sliver cut off the table bowl's foot (3)."""
    labels = np.full((60, 60), -1, dtype=np.int32)
    labels[20:50, 0:30] = 0
    labels[8:20, 5:20] = 1
    labels[20:50, 35:55] = 2
    labels[50:53, 35:55] = 3
    xy = np.zeros((60 * 60, 2))
    h = np.zeros(60 * 60)
    rng = np.random.default_rng(0)
    for k, (c, r, lo, hi) in enumerate([((0.15, 0.15), 0.15, 0.0, 0.22), ((0.15, 0.15), 0.05, 0.225, 0.28),
                                        ((0.15, -0.15), 0.06, 0.01, 0.07), ((0.15, -0.15), 0.06, 0.0, 0.01)]):
        idx = np.flatnonzero(labels.ravel() == k)
        xy[idx] = _disc(c, r, len(idx), seed=k)
        h[idx] = rng.uniform(lo, hi, len(idx))
        if k == 0:
            top = idx[: len(idx) // 2]
            h[top] = 0.22  # the cabinet's top, all over its square
    return labels, xy, h


def test_a_bowl_on_the_cabinet_rests_on_its_top_a_sliver_supports_nothing():
    """``supports``: the bowl on the cabinet stands on it and rests at its top (22 cm); the bowl
    on the table has no support (its flat sliver is too small and too low to bear it) and rests on
    the table; the cabinet rests on the table."""
    from reground_ppl.perception.stacked import supports

    labels, xy, h = _stack_scene()
    out = supports(labels, 4, xy, h)
    assert out[1][0] == 0 and out[1][1] == pytest.approx(0.22, abs=1e-6)
    assert out[0] == (-1, 0.0) and out[2] == (-1, 0.0)


def test_stacked_objects_stand_where_the_grid_reads_on():
    """An object on a support is placed in the middle of the grid layer above its support's
    position (7.5 cm layers: the cabinet's centre 11.3 cm in layer 1, the bowl on it in layer 2,
    a cup on that bowl in layer 3), whatever its metric centre, and, on a support narrower than two
    cells (the ramekin), at most a cell from it across the table (a bowl leaning 8.5 cm behind
    the ramekin's centre, two 5 cm cells: the middle of the next cell); on the wide cabinet the
    bowl keeps its cells; without a grid, or on the table, positions are the geometry's centres;
    the geometry's centre of a stacked object is half-way between its base and its top, and of
    one whose near part is hidden half its width before its far edge."""
    from types import SimpleNamespace

    from reground_ppl.frame import DEFAULT_WORKSPACE, GridSpec
    from reground_ppl.perception.attributes import geometry
    from reground_ppl.perception.pipeline import stacked_positions

    grid = GridSpec((16, 16, 4), DEFAULT_WORKSPACE)
    percepts = [SimpleNamespace(support=s) for s in (-1, 0, 1, -1, -1, 4)]
    geoms = [SimpleNamespace(position=p, width_y=w) for p, w in (
        ((0.2, 0.2, 0.113), 0.3), ((0.21, 0.31, 0.255), 0.11), ((0.2, 0.32, 0.29), 0.08),
        ((0.4, -0.2, 0.02), 0.1), ((0.444, -0.202, 0.021), 0.09), ((0.53, -0.224, 0.07), 0.11))]
    out = stacked_positions(percepts, geoms, grid)
    assert [p[2] for p in out] == pytest.approx([0.113, 0.1875, 0.2625, 0.02, 0.021, 0.1125])
    assert out[1][:2] == pytest.approx((0.21, 0.31))  # two cells from the cabinet's centre: kept
    assert out[5][:2] == pytest.approx((0.475, -0.224))  # the ramekin's cell 8, the bowl's 10 -> 9
    assert [tuple(p) for p in stacked_positions(percepts, geoms, None)] == [g.position for g in geoms]
    pts = np.column_stack([_disc((0.2, 0.25), 0.05), np.linspace(0.23, 0.28, 400)])
    g = geometry(pts, base=0.226)
    assert g.position[2] == pytest.approx(0.5 * (0.226 + np.percentile(pts[:, 2], 98)))
    assert g.height == pytest.approx(np.percentile(pts[:, 2], 98) - 0.226)
    assert geometry(pts).position[2] == pytest.approx(0.5 * np.percentile(pts[:, 2], 98))
    far = pts[pts[:, 0] > 0.22]  # a bowl in a drawer: its near part hidden behind the drawer's front
    lo, hi = np.percentile(far, 2, axis=0), np.percentile(far, 98, axis=0)
    assert geometry(far, hidden=True).position[0] == pytest.approx(hi[0] - 0.5 * (hi[1] - lo[1]))
    assert abs(geometry(far, hidden=True).position[0] - 0.2) < abs(geometry(far).position[0] - 0.2)


def test_the_bowl_a_layer_above_the_cabinet_is_the_one_on_it(tmp_path, capsys):
    """The grounder reads "on" as the cell above the reference's (or a neighbour of it): with the
    stacked bowl a layer above the cabinet (libero_spatial task 9, init 0, as perceived), "the
    black bowl on the wooden cabinet" is that bowl, not the one on the stove."""
    import json

    ws = {"x": [0.0, 0.8], "y": [-0.4, 0.4], "z": [0.0, 0.3]}
    anchors = [("bowl-1", (0.21, 0.266, 0.1875), "bowl"), ("bowl-2", (0.501, 0.137, 0.1125), "bowl"),
               ("cabinet-1", (0.197, 0.234, 0.113), "cabinet"), ("plate-1", (0.206, -0.216, 0.009), "plate"),
               ("ramekin-1", (0.45, -0.207, 0.021), "ramekin"), ("stove-1", (0.511, 0.107, 0.015), "stove")]
    doc = {"workspace": ws, "anchors": [{"id": i, "position": list(p), "labels": {c: 1.0},
                                         **({"color": "black"} if c == "bowl" else {})} for i, p, c in anchors]}
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(doc))
    assert main(["ground", str(path), "pick up the black bowl on the wooden cabinet and place it on the plate",
                 "--json"]) == 0
    steps = json.loads(capsys.readouterr().out)["steps"]
    assert steps[0]["target"] == "bowl-1" and steps[1]["reference"] == "plate-1"


def test_a_libero_pick_records_its_grasp_as_the_interface_says(spatial8):
    """The loop's grasp retry reads the last attempt's grasp kind through ``grasp_kind``; LIBERO's
    arm once recorded the bare kind, and the retry of its first missed grasp raised."""
    from reground_ppl.action.interface import grasp_kind
    from reground_ppl.action.libero import LiberoArm
    from reground_ppl.anchoring.scene import Anchor

    spatial8.reset(0)
    arm = LiberoArm(spatial8)
    arm.park()
    res = arm.pick(Anchor(id="bowl-1", position=(0.45, -0.25, 0.02), labels={"bowl": 1.0}), [])
    assert isinstance(res.detail["grasp"], dict), res.to_json()
    assert grasp_kind(res.detail) in ("rim", "top"), res.to_json()
    assert grasp_kind({}) is None and grasp_kind({"grasp": None}) is None
