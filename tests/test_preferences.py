"""User preferences: the larger weight of an ``or`` decides the route (reliable method)."""

from __future__ import annotations

import pytest

import pibb_tl
from pibb_tl.training import evaluate, route_branches, train


def test_route_branches_replace_the_first_weighted_or():
    phi = pibb_tl.parse("(F A @1 | F B @2) & F G & (!G U (A | B)) & G !O")
    branches = route_branches(phi)
    assert [str(b) for b in branches] == [
        "F A & F G & (!G U (A | B)) & G !O",
        "F B & F G & (!G U (A | B)) & G !O",
    ]
    # the unweighted | inside U is not a preference, and neither is a plain formula
    assert route_branches(pibb_tl.parse("F A | F B")) == [pibb_tl.parse("F A | F B")]
    nested = pibb_tl.parse("(G !O & (F (A @3 | B @1) | F C)) @2 | F E @1")
    assert [str(b) for b in route_branches(nested)] == ["G !O & (F (A @3 | B @1) | F C)", "F E"]


@pytest.mark.parametrize("variant, preferred", [("case2-prefer-a", "A"), ("case2-prefer-b", "B")])
@pytest.mark.parametrize("seed", [10, 11, 12])
def test_case2_route_follows_the_weight(variant, preferred, seed):
    result = train(variant, seed=seed, progress=False)
    assert result.satisfied and result.route[0] == preferred, result.route
    # both routes were found, so the weights really chose
    routes = {evaluate(result.task, r.theta)["satisfied"] and r.branch for r in result.restarts}
    assert len(routes - {False}) == 2


@pytest.mark.parametrize("task, preferred, avoided", [("ur5e-reagent", "B", "A"), ("ur5e-reagent-prefer-a", "A", "B")])
def test_ur5e_route_follows_the_weight(task, preferred, avoided):
    result = train(task, seed=0, progress=False, max_updates=30)
    info = evaluate(result.task, result.theta)
    assert result.satisfied, result.summary()
    assert result.route == [preferred, "G"], result.route
    assert info["contacts"] == 0 and not info["unreachable"]
    assert info["tracking_error_max"] < 5e-3
