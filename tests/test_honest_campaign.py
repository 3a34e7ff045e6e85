"""The honest-plant study: false alarms inside the assumptions and outside them.

The report is checked on a table made by hand; the worker on single runs of the paper
preset, each effect verified in the run itself (the payload in the plant, the noise beyond
the bound, the held voltage of the discrete controller) and the false alarms it causes on
the ARR that models the effect's joint.
"""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from bondgraph.campaign import CampaignTable
from robots.campaign import (
    COULOMB_JOINT,
    EFFECTS,
    HonestSpec,
    HonestWorker,
    honest_report,
    honest_specs,
    scara_system,
)
from robots.cli import add_campaign_arguments
from robots.scara import PAYLOAD


def test_report_separates_inside_and_outside_by_hand():
    rows = [{"effect": "none", "level": None, "false_alarm": False, "max_ratio": 0.4}] * 5
    rows += [
        {"effect": "coulomb", "level": 0.2, "false_alarm": True, "max_ratio": 2.0,
         "false_alarm_arrs": "ARR10"},
        {"effect": "coulomb", "level": 0.05, "false_alarm": False, "max_ratio": 0.9},
        {"effect": "coulomb", "level": 0.1, "false_alarm": False, "max_ratio": 0.97},
        {"effect": "coulomb", "level": 0.1, "false_alarm": True, "max_ratio": 1.1,
         "false_alarm_arrs": "ARR10;ARR2"},
        {"effect": "noise-laplace", "level": 1.0, "false_alarm": False, "max_ratio": 0.8},
    ]  # fmt: skip
    rep = honest_report(CampaignTable(rows))
    inside = rep["inside"]
    assert (inside["runs"], inside["false_alarms"], inside["false_alarm_rate"]) == (5, 0, 0.0)
    # 0 in n: the exact 95 % upper bound is 1 - 0.025^(1/n)
    assert inside["ci95"][0] == 0.0
    assert inside["ci95"][1] == pytest.approx(1 - 0.025 ** (1 / 5), rel=1e-9)
    cou = rep["outside"]["coulomb"]
    assert [e["level"] for e in cou["levels"]] == [0.05, 0.1, 0.2]
    assert [e["false_alarms"] for e in cou["levels"]] == [0, 1, 1]
    assert cou["levels"][1]["false_alarm_rate"] == 0.5
    assert cou["levels"][1]["arrs"] == ["ARR10", "ARR2"]
    assert (cou["alarms_start"], cou["last_silent"]) == (0.1, 0.05)
    assert cou["max_ratio_by_level"]["0.1"] == 1.1
    noise = rep["outside"]["noise-laplace"]
    assert (noise["alarms_start"], noise["last_silent"]) == (None, None)


def test_specs_draw_the_payload_over_its_whole_range():
    specs = honest_specs(8, seed=3, effects={"payload": (0.5,), "discrete": (0.01,)})
    assert [s.effect for s in specs] == ["none"] * 8 + ["payload"] * 8 + ["discrete"] * 8
    loads = [s.params[PAYLOAD] for s in specs]
    assert min(loads) >= 0.0 and max(loads) <= 1.0
    corners = [s for s in specs if s.draw == "corner"]
    assert {s.params[PAYLOAD] for s in corners} == {0.0, 1.0}  # 0 kg is not floored
    row = specs[8].to_row()
    assert (row["effect"], row["level"], row["inside"]) == ("payload", 0.5, False)
    assert specs[0].to_row()["inside"] is True


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"effects": {"backlash": (1.0,)}}, "backlash"), ({"runs": 0}, "runs per cell")],
)
def test_bad_study_options_are_errors(kwargs, match):
    args = {"runs": 2, **kwargs}
    with pytest.raises(ValueError, match=match):
        honest_specs(**args)


def test_cli_option():
    a = add_campaign_arguments(argparse.ArgumentParser()).parse_args(["--honest", "--runs", "3"])
    assert a.honest and a.runs == 3
    assert set(EFFECTS) >= {"payload", "coulomb", "noise-gaussian", "noise-laplace", "discrete"}


@pytest.fixture(scope="module")
def paper():
    return scara_system("paper")


def _spec(effect, level, seed=0):
    return HonestSpec(0, seed, {}, "nominal", effect=effect, level=level)


def test_inside_the_assumptions_no_false_alarm(paper):
    row = HonestWorker("paper")(_spec("none", None))
    assert row["false_alarm"] is False
    assert row["payload"] == 0.5 and row["max_ratio"] < 1.0


def test_payload_beyond_its_range_alarms_on_the_quill(paper):
    row = HonestWorker("paper")(_spec("payload", 1.0))
    assert row["payload"] == 2.0  # the top of the declared range, 1 kg, plus the level
    assert row["false_alarm"] is True
    assert "ARR12" in row["false_alarm_arrs"].split(";")  # the quill's mechanical ARR


def test_coulomb_friction_alarms_on_its_joint(paper):
    row = HonestWorker("paper")(_spec("coulomb", 0.5))
    fired = row["false_alarm_arrs"].split(";")
    mech = [a.name for a in paper.arrs if paper.joint_of[a.name] == COULOMB_JOINT
            and paper.kind_of[a.name] == "mechanical"]  # fmt: skip
    assert row["false_alarm"] is True and fired == mech


def test_the_effects_are_in_the_plant(paper):
    """Noise beyond the bound and the held voltage, seen in the runs themselves."""
    bound = paper.preset.current_bound
    run = paper.run(seed=1, t_end=2.0, noise="gaussian")
    err = run.measured["i1"] - run.true["i1"]
    beyond = np.mean(np.abs(err) > bound)
    assert 0.03 < beyond < 0.06  # normal with sd b/2: 4.55 % beyond b
    from robots.campaign import _discrete_controllers

    period = 0.01
    run = paper.run(t_end=0.5, controllers=_discrete_controllers(paper, period, paper.payload))
    U = run.inputs["U1"]
    k = np.floor(run.t / period + 1e-9).astype(int)
    for j in np.unique(k):  # constant between the controller's sample instants
        seg = U[k == j]
        assert np.ptp(seg) == 0.0, j
    assert len(np.unique(U)) > 10  # and it does change from period to period
    # the quill starts held: its first period's voltage is the hold voltage
    assert run.inputs["U4"][0] == pytest.approx(paper.hold_voltage())
