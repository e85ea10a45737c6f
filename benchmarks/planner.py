"""The planner (robot/planner.py) against the exact grid on 3 joints, and its time on more.

    python benchmarks/planner.py [--seed 2026] [--candidates 200] [--tasks 20] [--smoke]

Agreement: for the PUMA's suite candidates 0 … candidates − 1 of the seed
(cosim/studies/suite.py `draw_task`) whose path keeps out of every zone, whether the
planner certifies the task (a densely re-checked self-motion keeping CERTIFIED_MARGIN) and
whether the exact grid does (robot/self_motion.py `certify`); the issue asks for ≥ 98 %.
A planner that certifies what the grid does not would be a wrong certificate: counted
apart. Time: the median and worst time to plan for the first `--tasks` candidates of the
seed whose path keeps out of every zone, for each of the planar 4R and 7R arms (the planner
as the suite's certificate calls it, every function built before the clock starts;
certified or not: one that is not tries every start, the slow case).
`--smoke`: 6 candidates and 2 tasks, for the tests.
"""

from __future__ import annotations

import argparse
import statistics
import time

from selfmotion.cosim.config import apply_override, parse_config
from selfmotion.cosim.run.task import protected_circles
from selfmotion.cosim.studies.suite import CERTIFIED_MARGIN, Arm, _task_config, draw_task
from selfmotion.robot.feasibility import path_problems
from selfmotion.robot.planner import plan_self_motion
from selfmotion.robot.self_motion import certify


def arm_of(preset: str | None) -> Arm:
    data: dict = {}
    if preset:
        apply_override(data, f"robot.preset={preset}")
    return Arm(parse_config(data))


def problem(arm: Arm, seed: int, candidate: int) -> tuple | None:
    """(path, circles, duration) of a candidate whose path keeps out of every zone."""
    task = draw_task(seed, candidate, arm)
    if task is None:
        return None
    path = task.path
    circles = protected_circles(_task_config(arm.cfg, task))
    if path_problems(arm.model, path, circles, task.duration, samples=401):
        return None
    return path, circles, task.duration


def agreement(seed: int, candidates: int) -> str:
    arm = arm_of(None)
    same = wrong = missed = compared = 0
    times = []
    for candidate in range(candidates):
        drawn = problem(arm, seed, candidate)
        if drawn is None:
            continue
        grid = certify(arm.model, *drawn, arm.joint_limits, CERTIFIED_MARGIN)
        start = time.perf_counter()
        planned = plan_self_motion(arm.model, *drawn, arm.joint_limits, CERTIFIED_MARGIN)
        times.append(time.perf_counter() - start)
        compared += 1
        same += grid.feasible == planned.certified
        wrong += planned.certified and not grid.feasible
        missed += grid.feasible and not planned.certified
    return (f"puma560, seed {seed}: planner and grid agree on {same} of {compared} tasks "
            f"({100 * same / compared:.1f} %); the grid certifies {missed} the planner does "
            f"not, the planner {wrong} the grid does not; planner median "
            f"{statistics.median(times):.2f} s, worst {max(times):.2f} s")


def planning_time(preset: str, seed: int, tasks: int) -> str:
    arm = arm_of(preset)
    times, certified, candidate = [], 0, 0
    while len(times) < tasks:
        drawn = problem(arm, seed, candidate)
        candidate += 1
        if drawn is None:
            continue
        if not times:  # the solvers built once, as in a suite's worker
            plan_self_motion(arm.model, *drawn, arm.joint_limits, CERTIFIED_MARGIN)
        start = time.perf_counter()
        planned = plan_self_motion(arm.model, *drawn, arm.joint_limits, CERTIFIED_MARGIN)
        times.append(time.perf_counter() - start)
        certified += planned.certified
    return (f"{preset}, seed {seed}: {tasks} tasks ({certified} certified), planning median "
            f"{statistics.median(times):.2f} s, worst {max(times):.2f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--candidates", type=int, default=200)
    parser.add_argument("--tasks", type=int, default=20)
    parser.add_argument("--smoke", action="store_true")
    parser.add_argument("--fmu", help="unused (the benchmarks' common arguments)")
    args = parser.parse_args()
    if args.smoke:
        args.candidates, args.tasks = 6, 2
    print(agreement(args.seed, args.candidates))
    for preset in ("planar-4r", "planar-7r"):
        print(planning_time(preset, args.seed, args.tasks))


if __name__ == "__main__":
    main()
