"""The safety verdict (plans judged against the obstacles themselves) and the obstacle models."""

from __future__ import annotations

import numpy as np
import pytest

from evaluation.cli import main
from problems.metrics import measure
from formulations import SOLVED, UNSAFE, solve
from problems.problem import Obstacle, Problem
from problems.scenario import load_scenario

FORMULATIONS = ("lp", "qp", "nlp", "lp_soft")


def readme_example(v0: float = 0.5) -> Problem:
    """The README's Python example: a vehicle cutting in at 8 m after 2 s, at 2 m/s."""
    return Problem.uniform(0.1, 300, v_max=5.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=v0,
                           obstacles=(Obstacle(s_in=8.0, t_in=2.0, t_out=7.0, v=2.0),))


@pytest.mark.parametrize("v0", [0.5, 1.0])
@pytest.mark.parametrize("formulation", FORMULATIONS)
def test_readme_example_default_plans_are_solved_and_safe(formulation, v0):
    r = solve(readme_example(v0), formulation)
    assert r.status == SOLVED, r.message
    (c,) = r.metrics.clearances
    assert c.ahead and c.safe and c.min_gap_m >= 0.0, c
    # on the exact model as well (m/s, m/s^2, m/s^3)
    assert r.metrics.max_v_violation <= 1e-6 and r.metrics.max_a_violation <= 1e-6
    if formulation != "qp":  # the QP has no jerk constraint
        assert r.metrics.max_jerk_violation <= 1e-6


@pytest.mark.parametrize("v0, overlap", [(0.5, {"lp": 3.68, "qp": 0.51, "nlp": 3.78}),
                                         (1.0, {"lp": 6.32, "qp": 5.49, "nlp": 6.35})])
def test_the_papers_algorithm_runs_into_the_readme_obstacle_and_says_so(v0, overlap):
    """Algorithm 1 as written judges the obstacle along times at the limit: the slow start
    arrives later, behind the cut-in, and drives through it (the overlaps the issue measured)."""
    for f, depth in overlap.items():
        r = solve(readme_example(v0), f, obstacle_model="paper")
        assert r.status == UNSAFE, (f, r.message)
        assert r.metrics.clearances[0].min_gap_m == pytest.approx(-depth, abs=0.01), f
        assert r.message.startswith("runs into obstacle 0") and f"overlap {depth:.3g} m" in r.message
        assert np.all(np.isfinite(r.v))  # the profile is kept, to be plotted


def test_wait_qp_yields_to_the_cut_in_that_the_paper_model_drives_through():
    p = load_scenario("wait")
    paper = solve(p, "qp", obstacle_model="paper")
    assert paper.status == UNSAFE and paper.metrics.clearances[0].min_gap_m == pytest.approx(-9.59, abs=0.01)
    safe = solve(p, "qp")
    assert safe.status == SOLVED and safe.metrics.clearances[0].min_gap_m > 0, safe.message
    assert safe.extras["obstacle_passes"] == 2  # the first plan met it; its own times lowered the ceiling


def test_a_plan_that_passes_before_the_cut_in_is_not_slowed():
    """wait: the LP is past s_in when the obstacle enters, so the obstacle does not change it."""
    p = load_scenario("wait")
    r = solve(p, "lp")
    free = solve(p.replace(obstacles=()), "lp")
    assert r.solved and not r.metrics.clearances[0].ahead
    assert r.objective == pytest.approx(free.objective, rel=1e-12)
    np.testing.assert_array_equal(r.v_hat, p.v_limit)


def test_an_obstacle_entering_behind_does_not_slow_the_plan():
    p = readme_example().replace(obstacles=(Obstacle(s_in=1.0, t_in=20.0, t_out=30.0, v=0.0),))
    r, free = solve(p, "lp"), solve(p.replace(obstacles=()), "lp")
    assert r.solved and not r.metrics.clearances[0].ahead
    assert r.objective == free.objective


def test_several_obstacles_at_once():
    """A lead vehicle and, later, a static block further on: the plan follows, then stops."""
    p = readme_example().replace(obstacles=(Obstacle(s_in=8.0, t_in=2.0, t_out=7.0, v=2.0),
                                            Obstacle(s_in=25.0, t_in=4.0, t_out=40.0, v=0.0)))
    for f in ("lp", "qp", "nlp"):
        r = solve(p, f)
        assert r.status == SOLVED, (f, r.message)
        assert all(c.ahead and c.min_gap_m >= 0 for c in r.metrics.clearances), (f, r.metrics.clearances)
        assert r.metrics.stalled_at_s is not None and r.metrics.stalled_at_s <= 25.0, f


def test_the_gap_is_minimised_between_grid_points():
    r"""One decelerating segment (v 2 -> 1 m/s over 3 m, a = -0.5, 2 s) behind an obstacle at
    1.5 m/s starting ``g0`` ahead: the gap :math:`g0 - 0.5\tau + 0.25\tau^2` is smallest at
    :math:`\tau = 1` s, ``g0 - 0.25``, while at both grid times it is ``g0``."""
    for g0, safe in ((0.3, True), (0.2, False)):
        p = Problem(s=[0.0, 3.0, 6.0], v_max=2.0, a_min=-1.0, a_max=1.0, j_min=-1.0, j_max=1.0, v0=2.0,
                    obstacles=(Obstacle(s_in=g0, t_in=0.0, t_out=1.5, v=1.5),))
        _, m = measure(p, np.array([4.0, 1.0, 0.0]), np.array([-0.5, -1 / 6, 0.0]))
        (c,) = m.clearances
        assert c.min_gap_m == pytest.approx(g0 - 0.25, abs=1e-12)
        assert c.t_min_gap_s == pytest.approx(1.0, abs=1e-12)
        assert c.s_ego_m == pytest.approx(1.75, abs=1e-12)
        assert c.safe is safe and m.safe is safe
        assert c.margin_to_d_beta_m == pytest.approx(g0 - 0.25 - p.d_beta, abs=1e-12)


def test_a_vehicle_at_rest_for_good_is_held_where_it_stopped():
    """A plan that ends at rest stays at its last point: an obstacle arriving there later is met."""
    p = Problem(s=[0.0, 1.0, 2.0], v_max=1.0, a_min=-1.0, a_max=1.0, j_min=-1.0, j_max=1.0, v0=1.0,
                obstacles=(Obstacle(s_in=5.0, t_in=10.0, t_out=20.0, v=-0.0),))
    b = np.array([1.0, 0.5, 0.0])
    _, m = measure(p, b, np.concatenate([np.diff(b) / 2.0, [0.0]]))
    (c,) = m.clearances
    assert c.ahead and c.min_gap_m == pytest.approx(3.0) and c.t_min_gap_s == pytest.approx(10.0)


def test_authors_model_reproduces_their_lp_travel_time():
    """Their filter on `normal` gives their LP; in their time convention, their 15.51 s."""
    from evaluation.authors import authors_travel_time

    p = load_scenario("normal")
    r = solve(p, "lp", obstacle_model="authors")
    assert r.solved and r.extras["obstacle_model"] == "authors"
    assert authors_travel_time(p.s, r.v) == pytest.approx(15.51, abs=0.005)


@pytest.mark.parametrize("formulation", FORMULATIONS)
def test_a_free_terminal_acceleration_relaxes_the_problem(formulation):
    """a_end="free" drops a_{N-1} = 0: the optimum can only improve, and stays exact-feasible."""
    p = Problem.uniform(0.2, 60, v_max=10.0, a_min=-1.0, a_max=1.0, j_min=-0.5, j_max=0.5, v0=0.5)
    zero, free = solve(p, formulation), solve(p, formulation, a_end="free")
    assert zero.solved and free.solved, (zero.message, free.message)
    assert zero.a[-1] == 0.0 and free.a[-1] > 0.05  # still accelerating at the end of the horizon
    assert free.objective <= zero.objective + 1e-7 * abs(zero.objective)
    assert free.objective < zero.objective - 1e-3  # and it does improve here
    m = free.metrics
    assert m.max_v_violation <= 1e-6 and m.max_a_violation <= 1e-6
    if formulation != "qp":
        assert m.max_jerk_violation <= 1e-6


def test_unknown_obstacle_model_and_a_end_are_one_line_errors():
    from problems.errors import UnknownNameError

    with pytest.raises(UnknownNameError, match="obstacle_model 'magic' is unknown"):
        solve(readme_example(), "lp", obstacle_model="magic")
    with pytest.raises(UnknownNameError, match="a_end 'loose' is unknown"):
        solve(readme_example(), "qp", a_end="loose")


def test_cli_exits_3_on_an_unsafe_plan_and_prints_the_overlap(capsys):
    assert main(["solve", "wait", "-f", "qp", "-o", "obstacle_model=paper"]) == 3
    out = capsys.readouterr().out
    assert "UNSAFE: runs into obstacle 0" in out and "overlap 9.59 m" in out
    assert main(["solve", "wait", "-f", "qp"]) == 0
    assert "safe: smallest gap" in capsys.readouterr().out
