"""The simulated robot room (ramrl.envs.robot): physics, perception, the RAM, Gymnasium."""

from __future__ import annotations

import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec
from gymnasium.utils.env_checker import check_env

import ramrl
from ramrl.envs import robot as R
from ramrl.errors import InvalidActionError, ShapeError, StateError, ValidationError


@pytest.fixture(scope="module")
def env() -> R.RobotNavigationEnv:
    return R.RobotNavigationEnv()


def _motions(action: int, surface: int, n: int = 4000, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    start = np.zeros((n, 3))
    end = R.integrate(start, action, rng.standard_normal((n, 4)), R.RobotParams(),
                      lambda x, y: np.full(x.shape, surface))
    return R.robot_frame_motion(start, end)


# -- the motion model ---------------------------------------------------------------------

def test_forward_on_cloth_is_three_quarters_of_wood_within_noise():
    wood, cloth = _motions(R.FORWARD, R.WOOD), _motions(R.FORWARD, R.CLOTH, seed=1)
    p = R.RobotParams()
    assert abs(wood[:, 0].mean() - p.forward_step) < 4 * p.forward_noise * 0.09 / 60
    ratio = cloth[:, 0].mean() / wood[:, 0].mean()
    # standard error of the ratio is about sqrt(2) * 0.08 / sqrt(4000) = 0.0018
    assert abs(ratio - 0.75) < 0.01
    assert abs(wood[:, 0].std() / wood[:, 0].mean() - p.forward_noise) < 0.01
    assert np.abs(wood[:, 1]).max() < 0.01                 # hardly any sideways motion
    assert abs(np.degrees(wood[:, 2]).std() - 2.5) < 0.2


def test_turns_change_heading_and_barely_move():
    for action, sign in ((R.TURN_LEFT, 1), (R.TURN_RIGHT, -1)):
        wood, cloth = _motions(action, R.WOOD), _motions(action, R.CLOTH)
        assert abs(np.degrees(wood[:, 2]).mean() - sign * 40) < 0.5
        assert abs(np.degrees(cloth[:, 2]).mean() - sign * 30) < 0.5
        assert np.hypot(wood[:, 0], wood[:, 1]).mean() < 0.006


def test_surface_change_mid_step_slows_the_robot():
    room = R.Room(cloth=((0.5, 0.0, 1.2192, 1.2192),), goal=(1.1, 1.1, 0.05),
                  start=(0.2, 0.2, 0.0))
    z = np.zeros((1, 4))
    end = R.integrate(np.array([[0.455, 0.6, 0.0]]), R.FORWARD, z, R.RobotParams(),
                      room.surface)
    # 0.045 m on wood (5 substeps), then 5 substeps at 0.75: 0.045 + 0.03375
    assert end[0, 0] - 0.455 == pytest.approx(0.045 + 0.03375, abs=1e-3)


def test_seeded_runs_are_identical_and_seeds_differ(env):
    def run(seed):
        out = []
        obs, info = env.reset(seed=seed)
        rng = np.random.default_rng(7)
        for _ in range(200):
            obs, r, term, trunc, info = env.step(int(rng.integers(3)))
            out.append((obs, r, term, trunc, tuple(info["pose"]), info["outcome"]))
            if term or trunc:
                obs, info = env.reset()
        return out
    assert run(3) == run(3)
    assert run(3) != run(4)


def test_pickle_round_trip_continues_identically(env):
    env.reset(seed=11)
    env.step(2)
    twin = pickle.loads(pickle.dumps(env))
    for a in (0, 2, 2, 1, 2):
        first, second = env.step(a), twin.step(a)
        assert first[:4] == second[:4]
        np.testing.assert_array_equal(first[4]["pose"], second[4]["pose"])
        if first[2] or first[3]:
            break


def test_boundary_goal_and_truncation():
    room = R.default_room()
    near_wall = R.Room(cloth=room.cloth, goal=room.goal, start=(0.03, 0.3, math.pi),
                       start_jitter=(0.0, 0.0))
    env = R.RobotNavigationEnv(room=near_wall)
    obs, info = env.reset(seed=0)
    obs, r, term, trunc, info = env.step(R.FORWARD)
    assert term and not trunc and obs == env.boundary_state
    assert info["episode_outcome"] == "boundary" and r == pytest.approx(-1.01)
    with pytest.raises(StateError):
        env.step(0)
    gx, gy, gr = room.goal
    near_goal = R.Room(cloth=(), goal=room.goal, start=(gx - gr - 0.04, gy, 0.0),
                       start_jitter=(0.0, 0.0))
    env = R.RobotNavigationEnv(room=near_goal)
    env.reset(seed=0)
    obs, r, term, trunc, info = env.step(R.FORWARD)
    assert term and info["episode_outcome"] == "goal" and r == pytest.approx(0.99)
    assert env.ram.kappa[obs] == R.GOAL
    env = R.RobotNavigationEnv(max_steps=3)
    env.reset(seed=0)
    results = [env.step(R.TURN_LEFT) for _ in range(3)]
    assert [(t, tr) for _, _, t, tr, _ in results] == [(False, False)] * 2 + [(False, True)]
    assert results[-1][4]["episode_outcome"] == "truncated"


def test_start_pose_is_jittered_around_the_nominal_start(env):
    poses = np.array([env.reset(seed=s)[1]["pose"] for s in range(50)])
    x, y, h = env.room.start
    assert np.abs(poses[:, 0] - x).max() <= 0.02 and np.abs(poses[:, 1] - y).max() <= 0.02
    assert np.abs(poses[:, 2] - h).max() <= math.radians(5) + 1e-12
    assert poses[:, 0].std() > 0.005


# -- Gymnasium contract ---------------------------------------------------------------------

def test_check_env_passes_without_warnings():
    spec = EnvSpec(id="RobotNavigationTest-v0", entry_point=R.RobotNavigationEnv,
                   kwargs={"resolution": (20, 20, 10), "render_mode": "rgb_array"})
    env = gym.make(spec)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


def test_bad_actions_and_step_before_reset():
    env = R.RobotNavigationEnv(resolution=(20, 20, 10))
    with pytest.raises(StateError):
        env.step(0)
    env.reset(seed=0)
    for bad in (3, -1, 1.5, None, "a", True):
        with pytest.raises(InvalidActionError):
            env.step(bad)
    env.step(np.int64(0))


def test_info_outcome_is_the_binned_motion_between_poses(env):
    obs, info = env.reset(seed=5)
    for a in (2, 0, 2, 1, 2):
        before = info["pose"]
        obs, _, term, _, info = env.step(a)
        motion = R.robot_frame_motion(before, info["pose"])
        np.testing.assert_allclose(motion, info["motion"])
        assert info["outcome"] == env.outcomes.index(motion)
        assert 0 <= info["outcome"] < env.ram.n_outcomes
        assert obs == env.discretize(info["pose"])
        if term:
            break


def test_too_coarse_resolution_is_rejected():
    with pytest.raises(ValidationError, match="forward step on cloth"):
        R.RobotNavigationEnv(resolution=(10, 10, 8))
    with pytest.raises(ValidationError, match="turn on cloth"):
        R.RobotNavigationEnv(resolution=(20, 20, 4))
    with pytest.raises(ShapeError):
        R.RobotNavigationEnv(resolution=(20, 20))
    R.RobotNavigationEnv(resolution=(10, 10, 8), allow_coarse=True)


# -- perception -------------------------------------------------------------------------------

def _straddles(env) -> np.ndarray:
    nx, ny, _ = env.resolution
    u = (np.arange(8) + 0.5) / 8
    xs = (np.arange(nx)[:, None] + u[None, :]) * env.cell_size[0]
    ys = (np.arange(ny)[:, None] + u[None, :]) * env.cell_size[1]
    surf = env.room.surface(xs[:, None, :, None], ys[None, :, None, :])    # (nx, ny, 8, 8)
    return surf.min(axis=(2, 3)) != surf.max(axis=(2, 3))


def test_classifier_accuracy_at_cell_centres(env):
    nx, ny, _ = env.resolution
    cx = (np.arange(nx) + 0.5) * env.cell_size[0]
    cy = (np.arange(ny) + 0.5) * env.cell_size[1]
    truth = env.room.surface(*np.meshgrid(cx, cy, indexing="ij"))
    straddle = _straddles(env)
    correct = env.surface_map == truth
    assert correct[~straddle].mean() >= 0.99
    assert correct[straddle].mean() >= 0.9          # reported separately in docs/robot.md
    assert (truth == R.CLOTH).any() and straddle.any()


def test_classifier_pixels_robust_to_lighting():
    room = R.default_room()
    image = R.render_overhead(room, np.random.default_rng(3))
    h, w, _ = image.shape
    xs = (np.arange(w) + 0.5) / w * room.size
    ys = room.size - (np.arange(h) + 0.5) / h * room.size
    truth = room.surface(*np.meshgrid(xs, ys))
    pred = R.ColourClassifier().predict(image)
    assert (pred == truth).mean() > 0.98
    # brightness varies a lot across the image, so a grey-level threshold would not do
    wood = image[truth == R.WOOD].astype(float).sum(axis=1)
    assert np.percentile(wood, 95) / np.percentile(wood, 5) > 1.3
    fitted = R.ColourClassifier().fit(image, np.where(np.arange(w)[None, :] % 7 == 0,
                                                      truth, -1))
    assert (fitted.predict(image) == truth).mean() > 0.98
    assert np.abs(fitted.means - R.HAND_TUNED_MEANS).max() < 0.05


def test_user_supplied_camera_image_sets_kappa():
    env = R.RobotNavigationEnv(resolution=(20, 20, 10))
    image = env.camera_image.copy()
    image[:] = R.NOMINAL_RGB[R.CLOTH].astype(np.uint8)   # an all-cloth room
    cloth_env = R.RobotNavigationEnv(resolution=(20, 20, 10), camera_image=image)
    live = ~cloth_env.ram.terminal_states
    assert (cloth_env.ram.kappa[live] == R.CLOTH).all()
    assert (env.ram.kappa[live] == R.WOOD).mean() > 0.8
    with pytest.raises(ShapeError):
        R.RobotNavigationEnv(resolution=(20, 20, 10), camera_image=np.zeros((5, 5)))


# -- the RAM ---------------------------------------------------------------------------------

def test_ram_is_consistent(env):
    ram = env.ram
    n = env.n_states
    assert ram.n_states == n == 40 * 40 * 10 + 1
    assert ram.type_names == R.TYPES and ram.action_names == R.ACTIONS
    np.testing.assert_allclose(ram.t[:2].sum(axis=2), 1.0)
    assert ((ram.eta >= 0) & (ram.eta < n)).all()
    assert ram.kappa[env.boundary_state] == R.BOUNDARY
    assert set(np.unique(ram.kappa)) == {0, 1, 2, 3}
    mdp = env.mdp
    np.testing.assert_allclose(np.asarray(mdp.P.sum(axis=1)).ravel(), 1.0)
    assert mdp.equals(ramrl.to_mdp(ram))
    # eta moves a forward step from a cell centre by one to four cells, never zero
    live = np.flatnonzero(~ram.terminal_states)
    fwd = ram.t[0, R.FORWARD] > 0
    assert (ram.eta[live][:, fwd] != live[:, None]).all()
    assert ram.t[0, R.FORWARD] @ env.outcomes.motion[:, 0] == pytest.approx(0.09, abs=1e-3)
    assert ram.t[1, R.FORWARD] @ env.outcomes.motion[:, 0] == pytest.approx(0.0675, abs=1e-3)


def test_structure_has_no_t(env):
    assert env.ram_structure.t is None
    np.testing.assert_array_equal(env.ram_structure.eta, env.ram.eta)


def test_transitions_match_to_mdp_within_the_measured_discretization_error(env):
    # From cell centres the RAM is what the simulator does up to outcome binning; from
    # anywhere in the cell it is an approximation. The bounds are the measured values of
    # docs/robot.md ("How good is the RAM?") with a margin for this smaller sample.
    centre = R.discretization_error(env, n_pairs=120, samples=300, within="centre", seed=1)
    cell = R.discretization_error(env, n_pairs=120, samples=300, within="cell", seed=1)
    assert centre["per_action"]["turn-left"] < 0.02
    assert centre["median_tv"] < 0.05 and centre["mean_tv"] < 0.08
    assert 0.2 < cell["mean_tv"] < 0.42
    assert cell["noise_floor"] < 0.02


def test_default_room_rewards_using_the_surface_map(env):
    # The policy planned as if everything were wood is worse than the optimal policy.
    ram = env.ram
    opt = ramrl.solve(ram, gamma=1.0)
    all_wood = ramrl.RAM(np.where(ram.kappa == R.CLOTH, R.WOOD, ram.kappa), ram.t, ram.eta,
                         ram.reward, ram.terminal)
    naive = ramrl.solve(all_wood, gamma=1.0)
    starts = np.array([env.reset(seed=s)[0] for s in range(20)])
    ev_opt = ramrl.evaluate_policy(ram, opt.policy, on_improper="flag")
    ev_naive = ramrl.evaluate_policy(ram, naive.policy, on_improper="flag")
    saved = ev_naive.steps[starts].mean() - ev_opt.steps[starts].mean()
    assert saved > 1.5
    (sx, sy, _), (gx, gy, _) = env.room.start, env.room.goal
    u = np.linspace(0, 1, 200)
    assert env.room.surface(sx + u * (gx - sx), sy + u * (gy - sy)).mean() > 0.5
