"""The robot part of the transfer study (issue 14) at --quick size: it runs end to end,
and what its summary claims holds in its own episode rows."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ramrl.agents import TypeModel
from ramrl.studies import _transfer_robot as T


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("robot")
    rows, infos, files = T.run_robot_parts(out, T.robot_preset(True), np.random.SeedSequence(1))
    table = pd.DataFrame(rows)
    return out, table, infos, files, T.summarize_robot(table, infos)


def test_rooms_move_the_cloth_and_add_a_surface():
    from ramrl.envs.robot import default_room

    moved, new = T.moved_room(), T.new_surface_room()
    assert moved.surface_names == default_room().surface_names == ("wood", "cloth")
    assert moved.cloth != default_room().cloth and moved.goal == default_room().goal
    assert new.surface_names == ("wood", "cloth", "carpet")


def test_quick_robot_part_runs_and_writes_its_prior(quick):
    out, table, infos, files, s = quick
    assert files == [str(out / "robot_prior.npz")]
    prior = TypeModel.load(out / "robot_prior.npz")
    assert prior.type_names == ("wood", "cloth") and (prior.z >= T.M).all()
    assert set(table.part) == {"robot-learn", *T.PARTS}
    assert list(table.columns) == ["part", "variant", "seed", "episode", "return", "steps",
                                   "unknown_pairs", "policy_value", "relearned"]
    pre = T.robot_preset(True)
    for part in T.PARTS:
        for variant in ("prior", "no-prior"):
            sub = table[(table.part == part) & (table.variant == variant)]
            assert len(sub) == pre["seeds"] * pre["runs"]


def test_quick_robot_summary_matches_its_rows(quick):
    _, table, infos, _, s = quick
    v_star = {(i["part"], i["seed"]): i["v_star"] for i in infos}
    for part in T.PARTS:
        first = table[(table.part == part) & (table.variant == "prior") & (table.episode == 1)]
        ratio = [pv / v_star[(part, sd)] for pv, sd in zip(first.policy_value, first.seed,
                                                           strict=True)]
        assert s[part]["prior"]["value_after_run_1_over_v_star_min"] == pytest.approx(
            min(ratio))
    moved = s["robot-moved"]
    # The prior covers wood and cloth: nothing is unknown in the moved room at step 1.
    assert moved["unknown_at_step_1"] == []
    assert s["moved_met"] == (moved["prior"]["value_after_run_1_over_v_star_min"] >= 0.95)
    new = s["robot-new"]
    assert new["unknown_at_step_1"] == ["carpet/forward", "carpet/turn-left",
                                        "carpet/turn-right"]
    assert all(p.startswith("carpet/") for p in new["learned"] + new["relearned"])
    assert s["new_met"] == (not new["unknown_at_end"])
    text = T.robot_markdown(s)
    assert "| paper/issue target | ours | met |" in text and T.ROBOT_TARGETS["new"] in text
