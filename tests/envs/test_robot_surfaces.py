"""The robot room with k named surfaces (issue 14): geometry, speeds, camera, classifier,
types by name across rooms, validation, and the defaults unchanged."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import ramrl.envs.robot as R
from ramrl.agents import TypeModel
from ramrl.errors import ShapeError, ValidationError

CARPET = ("carpet", 0.55, 0.6)
RUBBER = ("rubber", 0.8, 0.5)
PARAMS = R.RobotParams(surfaces=(CARPET, RUBBER))


def _room(*regions) -> R.Room:
    return replace(R.default_room(), regions=tuple(regions))


# -- geometry and speeds ------------------------------------------------------------------

def test_regions_paint_in_order_and_name_the_surfaces():
    room = _room(("carpet", (0.1, 0.1, 0.5, 0.5)), ("rubber", (0.3, 0.3, 0.7, 0.7)),
                 ("wood", (0.35, 0.35, 0.45, 0.45)), ("carpet", (0.6, 0.55, 0.65, 0.66)))
    assert room.surface_names == ("wood", "cloth", "carpet", "rubber")
    names = room.surface_names
    pts = {(0.2, 0.2): "carpet", (0.4, 0.2): "carpet", (0.32, 0.32): "rubber",  # rubber on top
           (0.4, 0.4): "wood",                                                   # the hole
           (0.62, 0.6): "carpet",       # a later carpet covers both the rubber and the cloth
           (0.5, 0.6): "rubber",        # rubber covers the cloth runner
           (0.9, 0.6): "cloth", (1.1, 0.2): "wood"}
    for (x, y), name in pts.items():
        assert names[int(room.surface(x, y))] == name, (x, y)


def test_default_room_and_params_have_two_surfaces():
    assert R.default_room().surface_names == R.SURFACES
    assert R.RobotParams().surface_names == R.SURFACES
    assert PARAMS.surface_names == ("wood", "cloth", "carpet", "rubber")
    assert PARAMS.speed("wood") == (1.0, 1.0) and PARAMS.speed("cloth") == (0.75, 0.75)
    assert PARAMS.speed("rubber") == (0.8, 0.5)
    assert R.RobotParams(surfaces={"carpet": (0.5, 0.4)}).speed("carpet") == (0.5, 0.4)


@pytest.mark.parametrize("surface, fwd, turn", [("carpet", 0.55, 0.6), ("rubber", 0.8, 0.5),
                                                ("cloth", 0.75, 0.75)])
def test_each_surface_moves_the_robot_at_its_own_speed(surface, fwd, turn):
    names = PARAMS.surface_names
    n, rng = 4000, np.random.default_rng(0)
    start = np.zeros((n, 3))
    z = rng.standard_normal((n, 4))
    out = {}
    for name in ("wood", surface):
        c = names.index(name)
        for a in (R.FORWARD, R.TURN_LEFT):
            end = R.integrate(start, a, z, PARAMS, lambda x, y, c=c: np.full(x.shape, c), names)
            out[name, a] = R.robot_frame_motion(start, end)
    # Same noise draws: the ratios are the factors up to the noise clipping (none here).
    np.testing.assert_allclose(out[surface, R.FORWARD][:, 0].mean()
                               / out["wood", R.FORWARD][:, 0].mean(), fwd, rtol=1e-3)
    np.testing.assert_allclose(out[surface, R.TURN_LEFT][:, 2].mean()
                               / out["wood", R.TURN_LEFT][:, 2].mean(), turn, rtol=1e-3)


def test_simulated_robot_slows_on_the_carpet():
    room = _room(("carpet", (0.0, 0.0, 1.2192, 0.4)))
    robot = R.SimulatedRobot(room, PARAMS)
    rng = np.random.default_rng(1)
    robot.pose_ = np.array([0.5, 0.2, 0.0])
    on_carpet = robot.execute(R.FORWARD, rng)[0] - 0.5
    robot.pose_ = np.array([0.5, 0.8, 0.0])
    on_wood = robot.execute(R.FORWARD, np.random.default_rng(1))[0] - 0.5
    # The same draws: the travel scales by the factor (the drift bends the arc a little).
    assert on_carpet == pytest.approx(0.55 * on_wood, rel=1e-3)


# -- validation ---------------------------------------------------------------------------

@pytest.mark.parametrize("surfaces, match", [
    ((("carpet", 0.5, 0.5), ("carpet", 0.6, 0.6)), "duplicate surface name 'carpet'"),
    ((("carpet", 0.0, 0.5),), r"carpet\) forward factor"),
    ((("carpet", 0.5, -1.0),), r"carpet\) turn factor"),
    ((("cloth", 0.5, 0.5),), "built in"),
    ((("goal", 0.5, 0.5),), "reserved"),
    ((("", 0.5, 0.5),), "non-empty string"),
    ((("carpet", 0.5),), r"surfaces\[0\] must be \(name, forward, turn\)"),
])
def test_bad_surface_speeds_are_refused(surfaces, match):
    with pytest.raises(ValidationError, match=match):
        R.RobotParams(surfaces=surfaces)


def test_bad_regions_are_refused():
    with pytest.raises(ValidationError, match=r"regions\[0\] \(carpet\) must have x0 < x1"):
        _room(("carpet", (0.5, 0.1, 0.4, 0.2)))
    with pytest.raises(ShapeError, match=r"regions\[0\] must be \(surface name"):
        _room(("carpet",))
    with pytest.raises(ValidationError, match="reserved"):
        _room(("boundary", (0.1, 0.1, 0.2, 0.2)))


def test_a_surface_without_speed_colour_or_class_is_refused():
    room = _room(("carpet", (0.3, 0.3, 0.5, 0.5)))
    with pytest.raises(ValidationError, match="surface 'carpet' has no speed"):
        R.SimulatedRobot(room)                                  # default params: 2 surfaces
    with pytest.raises(ValidationError, match="surface 'felt' has no colour"):
        R.SimulatedRobot(_room(("felt", (0.3, 0.3, 0.5, 0.5))),
                         R.RobotParams(surfaces=(("felt", 0.5, 0.5),)))
    with pytest.raises(ValidationError, match="'carpet', which the colour classifier does not"):
        R.RobotNavigationEnv((15, 15, 8), room=room, params=PARAMS, model_samples=200,
                             classifier=R.ColourClassifier())
    with pytest.raises(ValidationError, match="give the 3 surface names"):
        R.ColourClassifier(np.zeros((3, 2)))
    with pytest.raises(ValidationError, match="names must be unique"):
        R.ColourClassifier(np.zeros((2, 2)), ("wood", "wood"))


# -- the camera and the k-class classifier --------------------------------------------------

def test_classifier_fitted_on_labelled_pixels_recovers_k_classes():
    room = _room(("carpet", (0.1, 0.8, 0.6, 1.1)), ("rubber", (0.7, 0.1, 1.1, 0.4)))
    robot = R.SimulatedRobot(room, PARAMS)
    image = robot.camera_image()
    truth = R.surface_labels(room, image.shape[:2])
    # A person labels clean patches: pixels 1 cm or more from any change of surface.
    labels = R.surface_labels(room, image.shape[:2], margin=0.01)
    assert (labels == -1).any() and set(np.unique(labels)) == {-1, 0, 1, 2, 3}
    fitted = R.ColourClassifier(np.zeros((4, 2)), room.surface_names).fit(image, labels)
    pred = fitted.predict(image)
    for c in range(4):
        assert (pred[truth == c] == c).mean() >= 0.99, room.surface_names[c]
    hand = R.ColourClassifier.hand_tuned(room.surface_names)
    np.testing.assert_allclose(fitted.means, hand.means, atol=0.03)
    assert (hand.predict(image) == truth).mean() >= 0.99


def test_each_surface_has_its_own_colour_and_texture():
    room = _room(("carpet", (0.1, 0.1, 0.5, 0.5)))
    image = R.render_overhead(room, np.random.default_rng(0), pixel_noise=0.0, lighting=0.0)
    truth = R.surface_labels(room, image.shape[:2], margin=0.01)
    chroma = R._chromaticity(image)
    means = np.array([chroma[truth == c].mean(axis=0) for c in range(3)])
    assert np.min(np.linalg.norm(means[:, None] - means[None], axis=-1)
                  + np.eye(3)) > 0.05                    # three distinct colours
    carpet = image[truth == 2].astype(float).sum(axis=-1)
    assert carpet.std() / carpet.mean() > 0.03            # the woven check shows
    with pytest.raises(ValidationError, match=r"colour of 'carpet' must be \(R, G, B\)"):
        R.render_overhead(room, np.random.default_rng(0), colours={"carpet": (1, 2)})


def test_hand_tuned_classifier_of_wood_and_cloth_is_the_default():
    hand = R.ColourClassifier.hand_tuned()
    np.testing.assert_array_equal(hand.means, R.HAND_TUNED_MEANS)
    assert hand.names == R.ColourClassifier().names == R.SURFACES


# -- the environment and types by name ------------------------------------------------------

@pytest.fixture(scope="module")
def env3() -> R.RobotNavigationEnv:
    room = _room(("carpet", (0.22, 0.40, 1.0, 0.55)))
    return R.RobotNavigationEnv((20, 20, 10), room=room, params=PARAMS, model_samples=3000)


def test_k_surface_env_types_kappa_and_t(env3):
    assert env3.type_names == ("wood", "cloth", "carpet", "boundary", "goal")
    assert (env3.boundary_type, env3.goal_type) == (3, 4)
    ram = env3.ram
    assert ram.type_names == env3.type_names and ram.terminal.tolist() == [0, 0, 0, 1, 1]
    assert ram.kappa[env3.boundary_state] == 3
    nx, ny, nh = env3.resolution
    cx = (np.arange(nx) + 0.5) * env3.cell_size[0]
    CX, CY = np.meshgrid(cx, (np.arange(ny) + 0.5) * env3.cell_size[1], indexing="ij")
    true = env3.room.surface(CX, CY)
    assert (env3.surface_map == true).mean() >= 0.99
    assert {2} <= set(np.unique(ram.kappa[:env3.n_cells]))
    # The carpet's forward outcome moves less far than wood's, by its factor.
    along = env3.outcomes.motion[:, 0]
    mean = {c: float(ram.t[c, R.FORWARD] @ along) for c in range(3)}
    assert mean[2] / mean[0] == pytest.approx(0.55, abs=0.02)
    assert mean[1] / mean[0] == pytest.approx(0.75, abs=0.02)
    # Steps report the surface under the robot and the type of its cell by name.
    obs, info = env3.reset(seed=0)
    assert info["cell_type"] in env3.type_names and info["surface"] == "wood"


def test_wood_and_cloth_motions_do_not_depend_on_further_surfaces():
    two = R._motion_samples(R.RobotParams(), 300, 0)
    four = R._motion_samples(PARAMS, 300, 0, PARAMS.surface_names)
    np.testing.assert_array_equal(four[:2], two)
    assert not np.allclose(four[2], four[0])


def test_a_type_model_applies_by_name_where_the_type_indices_differ():
    rect_a, rect_b = (0.3, 0.8, 0.6, 1.1), (0.7, 0.1, 1.1, 0.4)
    room_a = _room(("carpet", rect_a), ("rubber", rect_b))
    room_b = _room(("rubber", rect_a), ("carpet", rect_b))       # rubber is type 2 here
    kw = dict(params=PARAMS, model_samples=2000)
    env_a = R.RobotNavigationEnv((20, 20, 10), room=room_a, **kw)
    env_b = R.RobotNavigationEnv((20, 20, 10), room=room_b, **kw)
    assert env_a.type_names[2:4] == ("carpet", "rubber")
    assert env_b.type_names[2:4] == ("rubber", "carpet")
    model = TypeModel.from_ram(env_a.ram, 100.0)
    counts, covered = model.align(env_b.ram)
    assert covered[:4].all() and not covered[4:].any()
    for name in ("wood", "cloth", "carpet", "rubber"):
        np.testing.assert_array_equal(counts[env_b.type_names.index(name)],
                                      env_a.ram.t[env_a.type_names.index(name)] * 100.0)
    # A wood/cloth model (the default room) applies to the 4-surface room: the new
    # surfaces are not covered, and its outcomes are among the bigger room's.
    two = R.RobotNavigationEnv((20, 20, 10), model_samples=2000)
    counts, covered = TypeModel.from_ram(two.ram, 10.0).align(env_b.ram)
    assert covered.any(axis=1).tolist() == [True, True, False, False, False, False]


# -- the defaults, bit for bit ------------------------------------------------------------

def test_defaults_are_unchanged_from_before_k_surfaces():
    """Values computed on main before issue 14's k surfaces (20 x 20 x 10, 2,000 model
    samples; Figure 5's RAM-Rmax unit at 15 x 15 x 8): the default room, motion model,
    camera, classifier and learner must reproduce them exactly."""
    from ramrl.studies._robot import RobotUnit, run_unit

    env = R.RobotNavigationEnv(resolution=(20, 20, 10), model_samples=2000)
    ram = env.ram
    assert env.outcomes.n == 61
    assert np.bincount(ram.kappa).tolist() == [3620, 240, 1, 140]
    assert int(ram.eta.astype(np.int64).sum()) == 503246345
    assert float(ram.t[1, 2].max()) == 0.4975 and int(ram.t[1, 2].argmax()) == 44
    assert float(ram.t[0, 0].max()) == 0.4395 and int(ram.t[0, 0].argmax()) == 24
    assert int(env.camera_image.astype(np.int64).sum()) == 18499399
    obs, _ = env.reset(seed=3)
    states = [obs]
    for a in (2, 2, 0, 2, 2, 1, 2, 2, 2, 2):
        states.append(env.step(a)[0])
    assert states == [299, 489, 689, 680, 1070, 1270, 1289, 1479, 1869, 2059, 2249]
    assert env.trajectory[-1].tolist() == [0.6779824426761203, 0.2617071325030886,
                                           -0.7721018769913046]
    env2 = R.RobotNavigationEnv(resolution=(20, 20, 10), model_samples=2000,
                                params=R.RobotParams(cloth_forward=0.6, cloth_turn=0.9))
    assert float(env2.ram.t[1, 2].max()) == 0.5245 and env2.outcomes.n == 58
    episodes, _ = run_unit(RobotUnit("ram-rmax", 4, (15, 15, 8), 0, runs=3))
    assert episodes["steps"].tolist() == [51, 13, 14]
    np.testing.assert_allclose(episodes["return"], [0.49, 0.87, 0.86], atol=1e-12)
    np.testing.assert_allclose(episodes["policy_value"], [0.88, 0.88, 0.88], atol=1e-12)
