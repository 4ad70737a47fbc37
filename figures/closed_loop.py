"""The closed loop on the paper's on-road scenarios: ``closed_loop_{stop,follow,cutin}.png/.pdf``.

For each of ``onroad_stop``, ``onroad_follow`` and ``onroad_cutin``: the LP and the NLP
re-planning at 10 Hz over the whole scenario while a vehicle with a 0.2 s actuator lag follows
their plans (``jerkplan simulate`` with its defaults): speed, acceleration, experienced jerk,
gap to the obstacle ahead and solve time per cycle over time. Solve times are this machine's.
"""

from __future__ import annotations

from pathlib import Path

from ._common import run, save

SCENARIOS = {"stop": "onroad_stop", "follow": "onroad_follow", "cutin": "onroad_cutin"}
FORMULATIONS = ("lp", "nlp")


def main(out_dir: str | Path | None = None, scenarios=SCENARIOS, **settings) -> list[Path]:
    """Write the figures; ``settings`` go to :func:`evaluation.simulate.simulate` (defaults: its own)."""
    from evaluation.simulate import simulate
    from evaluation.simulate_plots import plot_closed_loop
    from problems.scenario import load_scenario

    written: list[Path] = []
    for stem, name in scenarios.items():
        problem = load_scenario(name)
        sims = [simulate(problem, f, progress=False, **settings) for f in FORMULATIONS]
        written += save(plot_closed_loop(sims), out_dir, f"closed_loop_{stem}")
    return written


if __name__ == "__main__":
    run(main)
