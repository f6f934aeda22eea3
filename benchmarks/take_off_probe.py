"""Can the wire enter a side branch at all? Open-loop manoeuvres from copies of one state.

    .venv/bin/python benchmarks/take_off_probe.py --case 16 --target 0
    .venv/bin/python benchmarks/take_off_probe.py --case 2 --target 0 --before 4 --push 0.25
    .venv/bin/python benchmarks/take_off_probe.py --case 16 --target 0 --catch --only-catch \
        --set guidewire=workhorse-sb --set motion=static

The scripted expert's failures on the synthetic test split are at sharp take-offs (>= 53 deg)
into narrow side branches (< 0.7 of the parent's radius). This separates the controller from
the physics: the expert drives the protocol episode (same seed as `coronarybench run`) until
its tip is `--before` mm short of the take-off, and the env is copied there. From each copy
one manoeuvre runs open loop: roll in place for n steps (either way; n up to `--max-roll`, so
the J-tip's bend sweeps the full circle), then push at `--push` for `--steps` steps with no
roll; or push while spinning the wire (the "drilling" technique). The expert's own
continuation from the same state is the first row. With ``--pull-back``: also go `--over` mm
past the opening, roll in place, draw the tip back slowly to 3 mm before it, then push (an
operator's way into a side branch). ``--pull-tip F ...``: pushes with an external force of F N
on the tip body toward the branch's centreline 4 mm past the take-off: if these enter and the
others do not, the walls leave the opening open and the wire does not reach it. ``--catch
[P ...]``: closed-loop pull-backs (`BendCatch`: the roll keeps the J-tip's bend on the
branch's side while the wire is drawn back, then a push at P from the branch's mouth). Per
manoeuvre:
whether the tip entered the branch (its projection on the planned path `--enter` mm past the
take-off, on the path), the furthest arclength reached on the path, the least remaining path,
the largest wall load. A take-off that no manoeuvre enters is a limit of the wire and walls,
not of the controller. ``--random N``: also N random action sequences of `--horizon` steps
(piecewise constant over 1-4 steps, insertion in [-0.6, 0.8], roll in [-1, 1]; seeded by
`--random-seed`, run in `--workers` processes), a search wider than the hand-made manoeuvres;
the best ones are printed with their actions.
"""

from __future__ import annotations

import argparse
import copy
import multiprocessing
import sys

import numpy as np

from coronarybench.agents import make_agent
from coronarybench.agents.expert import ROLL_PER_STEP, bend_angle_toward
from coronarybench.agents.ostium import ostium_axes, ostium_frame, take_offs
from coronarybench.agents.polyline import point_at, project_on_polyline
from coronarybench.cli.options import parse_overrides
from coronarybench.eval.protocol import trial_seed
from coronarybench.sim.contact_load import MODEL_FORCE_PER_N
from coronarybench.tasks.coronary_nav import CoronaryNavEnv


def snapshot(env: CoronaryNavEnv) -> CoronaryNavEnv:
    """An independent copy of the env (MuJoCo model and data included; modules shared)."""
    return copy.deepcopy(env, {id(m): m for m in list(sys.modules.values())})


def run_manoeuvre(env: CoronaryNavEnv, info: dict, actions, agent, s_j: float, enter_mm: float):
    """Step `env` with `actions` (a list, or None: `agent` decides, for len(`actions`) steps);
    returns (entered, furthest on-path arclength, least remaining path, largest wall load)."""
    entered, s_max, rem_min, force = False, -np.inf, np.inf, 0.0
    sim = env._nav.sim
    for a in actions:
        if a is not None and a[0] == "pull":  # external force on the tip body toward the branch
            v = point_at(np.asarray(info["planned_path"]), s_j + 4.0) - np.asarray(info["tip"])
            sim.data.xfrc_applied[:] = 0.0
            sim.data.xfrc_applied[sim._seg_body[-1], :3] = (
                a[1] * MODEL_FORCE_PER_N * v / max(np.linalg.norm(v), 1e-9)
            )
            a = (a[2], 0.0)
        action = agent.act(None, info) if a is None else np.asarray(a, dtype=np.float32)
        _, _, term, trunc, info = env.step(action)
        s, _ = project_on_polyline(np.asarray(info["planned_path"]), info["tip"])
        if info["on_path"]:
            s_max = max(s_max, s)
            entered |= s > s_j + enter_mm
        rem_min = min(rem_min, float(info["remaining_path_mm"]))
        force = max(force, float(info["wall_force_n"]))
        if term or trunc:
            break
    return entered, s_max, rem_min, force


class BendCatch:
    """Closed-loop pull-back (``--catch``): push to `over_mm` past the junction, then draw the
    wire back at `pull` with the roll keeping the J-tip's bend toward the branch's side; once
    the tip is in the branch's mouth (`mouth_along` mm along the branch's first 4 mm, within
    `mouth_off` mm of that axis) push at `push` with the bend aimed along the branch. Privileged
    state, as the expert's (agents/ostium.py's frame). `caught`: the step the mouth was reached."""

    def __init__(self, s_j: float, over_mm: float, pull: float, push: float, gain: float = 0.7):
        self.s_j, self.over_mm, self.pull, self.push, self.gain = s_j, over_mm, pull, push, gain
        self.mouth_along, self.mouth_off = 0.5, 0.8
        self.phase, self.step, self.caught = "over", 0, None

    def _roll_to(self, info: dict, direction: np.ndarray) -> float:
        """Roll command turning the J-tip's bend toward `direction` (the expert's measure)."""
        angle = bend_angle_toward(info, direction)
        return float(np.clip(self.gain * angle / ROLL_PER_STEP, -1.0, 1.0))

    def act(self, obs, info: dict) -> np.ndarray:
        self.step += 1
        path, tip = np.asarray(info["planned_path"]), np.asarray(info["tip"])
        _, _, side = ostium_axes(path, self.s_j)
        x = float(ostium_frame(path, self.s_j, tip)[0, 0])
        a, b = point_at(path, self.s_j), point_at(path, self.s_j + 4.0)
        axis = (b - a) / max(np.linalg.norm(b - a), 1e-9)
        along = float((tip - a) @ axis)
        off = float(np.linalg.norm(tip - a - along * axis))
        if self.phase == "over" and x > self.over_mm:
            self.phase = "back"
        if self.phase == "back" and along > self.mouth_along and off < self.mouth_off:
            self.phase, self.caught = "push", self.step
        if self.phase == "over":
            return np.array([0.3, self._roll_to(info, side)], dtype=np.float32)
        if self.phase == "back":
            return np.array([self.pull, self._roll_to(info, side)], dtype=np.float32)
        return np.array([self.push, self._roll_to(info, b - a)], dtype=np.float32)


def random_plans(n: int, horizon: int, seed: int) -> list[list[tuple[float, float]]]:
    """`n` seeded random action sequences of `horizon` steps, piecewise constant over 1-4."""
    rng = np.random.default_rng(seed)
    plans = []
    for _ in range(n):
        seq: list[tuple[float, float]] = []
        while len(seq) < horizon:
            a = (float(rng.uniform(-0.6, 0.8)), float(rng.uniform(-1.0, 1.0)))
            seq += [a] * int(rng.integers(1, 5))
        plans.append(seq[:horizon])
    return plans


_POOL_STATE: tuple = ()  # (env, info, agent, s_j, enter_mm), inherited by forked workers


def _run_plan(actions) -> tuple:
    env, info, agent, s_j, enter_mm = _POOL_STATE
    return run_manoeuvre(snapshot(env), info, actions, copy.deepcopy(agent), s_j, enter_mm)


def run_random(env, info, agent, s_j: float, args: argparse.Namespace) -> int:
    """Run `args.random` random sequences from the copied state; print the best; entries."""
    global _POOL_STATE
    plans = random_plans(args.random, args.horizon, args.random_seed)
    _POOL_STATE = (env, info, agent, s_j, args.enter)
    if args.workers > 1:
        with multiprocessing.get_context("fork").Pool(args.workers) as pool:
            results = pool.map(_run_plan, plans, chunksize=1)
    else:
        results = [_run_plan(p) for p in plans]
    order = np.argsort([-r[1] for r in results])
    n_in = sum(bool(r[0]) for r in results)
    print(f"random search: {n_in} of {len(plans)} sequences of {args.horizon} steps entered")
    print(f"{'rank':4s} {'entered':7s} {'s max':>6s} {'rem min':>8s} {'F max':>6s}  actions")
    for rank, i in enumerate(order[: args.show], 1):
        entered, s_max, rem_min, force = results[i]
        acts = " ".join(f"{a:+.1f}/{r:+.1f}" for a, r in plans[i])
        print(f"{rank:4d} {'yes' if entered else 'no':7s} {s_max:6.1f} {rem_min:8.1f} "
              f"{force:6.2f}  {acts}")  # fmt: skip
    return n_in


def add_episode_args(ap: argparse.ArgumentParser) -> None:
    """The options that pick the episode and the take-off (shared with take_off_plot.py)."""
    ap.add_argument("--dataset", default="synthetic")
    ap.add_argument("--split", default="test")
    ap.add_argument("--case", type=int, default=16)
    ap.add_argument("--target", type=int, default=0)
    ap.add_argument("--trial", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0, help="protocol base seed")
    ap.add_argument("--take-off", type=int, default=-1, help="which take-off (default the last)")
    ap.add_argument("--before", type=float, default=6.0, help="stop this far before it (mm)")
    ap.add_argument("--push", type=float, default=0.3, help="insertion command of the push")
    ap.add_argument("--set", dest="settings", action="append", default=[], help="task config")
    ap.add_argument("--agent-set", dest="agent_settings", action="append", default=[])


def drive_to_take_off(args: argparse.Namespace):
    """The protocol episode of `args` (seeds as `coronarybench run`) driven by the expert until
    its tip is `args.before` mm short of the take-off (sharper than 46 deg into a narrower
    branch) that `args.take_off` picks: (env, agent, info, take-off arclength, parent radius,
    steps taken)."""
    env = CoronaryNavEnv(dataset=args.dataset, split=args.split, **parse_overrides(args.settings))
    agent = make_agent("expert", **parse_overrides(tuple(args.agent_settings)))
    name = env.cases.names[args.case]
    seed = trial_seed(args.seed, name, args.target, args.trial)
    _, info = env.reset(seed=seed, options={"case": args.case, "target": args.target})
    agent.reset(seed)
    path, radii = np.asarray(info["planned_path"]), np.asarray(info["path_radii"])
    offs = take_offs(path, radii, min_turn_rad=0.8)
    if not offs:
        raise SystemExit(f"{name} target {args.target}: no take-off sharper than 46 deg")
    s_j, r_parent = offs[args.take_off]
    step = 0
    while project_on_polyline(np.asarray(info["planned_path"]), info["tip"])[0] < s_j - args.before:
        _, _, term, trunc, info = env.step(agent.act(None, info))
        step += 1
        if term or trunc:
            raise SystemExit(f"the episode ended at step {step}, before the take-off")
    return env, agent, info, s_j, r_parent, step


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    add_episode_args(ap)
    ap.add_argument("--steps", type=int, default=12, help="control steps of the push")
    ap.add_argument("--max-roll", type=int, default=8, help="roll-in-place steps, either way")
    ap.add_argument("--enter", type=float, default=3.0, help="mm past the take-off = entered")
    ap.add_argument(
        "--pull-tip",
        type=float,
        nargs="*",
        default=[],
        help="also pushes with an external force (N) on the tip toward 4 mm into the branch",
    )
    ap.add_argument("--pull-back", action="store_true", help="also pull-back manoeuvres")
    ap.add_argument("--over", type=float, default=3.0, help="pull-back: go this far past (mm)")
    ap.add_argument("--only-pull-back", action="store_true", help="no roll-and-push manoeuvres")
    ap.add_argument("--only-catch", action="store_true", help="with --catch: nothing else")
    ap.add_argument(
        "--catch",
        type=float,
        nargs="*",
        default=None,
        help="closed-loop pull-backs (BendCatch), one per push speed given (default 0.08 0.15 "
        "0.25): 5 mm past, back at -0.15 with the bend on the branch side, push from the mouth",
    )
    ap.add_argument("--random", type=int, default=0, help="also N random sequences")
    ap.add_argument("--horizon", type=int, default=24, help="steps of a random sequence")
    ap.add_argument("--random-seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1, help="processes for --random")
    ap.add_argument("--show", type=int, default=8, help="random sequences printed (best)")
    ap.add_argument("--only-random", action="store_true", help="with --random: nothing else")
    args = ap.parse_args()

    env, agent, info, s_j, r_parent, step = drive_to_take_off(args)
    name = env.cases.names[args.case]
    print(f"{name} target {args.target} trial {args.trial}: take-off at s {s_j:.1f} mm "
          f"(parent r {r_parent:.2f} mm), env copied at step {step}, "
          f"{args.before:g} mm before it; push {args.push:g} for {args.steps} steps")  # fmt: skip
    # Are the side branch's first balls among the tip's wall candidates (an open opening)?
    sim, tree, nodes = env._nav.sim, env.cases.tree(args.case), env._tgt.path
    side = [int(n) for n in nodes if tree.branch[n] == tree.branch[nodes[-1]]][:8]
    if sim._cand is not None:
        tip_cand = set(sim._cand[np.asarray(sim.scene.pool.segment) == sim.n_seg - 1].ravel())
        print(f"the branch's first {len(side)} balls: {len(tip_cand & set(side))} among the "
              f"tip pieces' wall candidates")  # fmt: skip
    push = [(args.push, 0.0)] * args.steps
    plans: list[tuple[str, list]] = [("expert's own continuation", [None] * args.steps)]
    for sign in (1.0, -1.0):
        for n in range(1, 0 if args.only_pull_back else args.max_roll + 1):
            plans.append((f"roll {sign:+.0f} x{n}, push", [(0.0, sign)] * n + push))
    plans.append(("push only", push))
    for sign in (1.0, -1.0):
        plans.append((f"push spinning {sign:+.0f}", [(args.push, sign)] * args.steps))
    for f_n in args.pull_tip:
        plans.append((f"push, tip pulled {f_n:g} N", [("pull", f_n, args.push)] * args.steps))
    if args.pull_back:
        # An operator's pull-back: past the opening, turn the bend, then draw the tip back
        # slowly along the parent's wall so that it drops into the ostium, then push.
        # to `--over` mm past the take-off, then back to 3 mm before it (insertion at full
        # speed is 25 mm/s, 3.33 mm a control step; the pull at -0.15 moves 0.5 mm a step)
        over = [(args.push, 0.0)] * int(np.ceil((args.before + args.over) / (args.push * 3.33)))
        back = [(-0.15, 0.0)] * int(np.ceil((args.over + 3.0) / 0.5))
        for sign in (1.0, -1.0):
            for n in range(0, args.max_roll + 1, 2):
                if n or sign > 0:
                    label = f"over, roll {sign:+.0f} x{n}, pull, push"
                    plans.append((label, over + [(0.0, sign)] * n + back + push))
    catches = {}
    if args.catch is not None:
        for speed in args.catch or [0.08, 0.15, 0.25]:
            label = f"catch, push {speed:g}"
            catches[label] = BendCatch(s_j, 5.0, -0.15, speed)
            plans.append((label, [None] * 60))
        if args.only_catch:
            plans = [p for p in plans if p[0] in catches]
    if args.random and args.only_random:
        plans = []
    if plans:
        print(f"{'manoeuvre':28s} entered  s max  rem min  F max (N)")
    n_in = 0
    for label, actions in plans:
        probe_agent = catches.get(label) or copy.deepcopy(agent)
        entered, s_max, rem_min, force = run_manoeuvre(
            snapshot(env), info, actions, probe_agent, s_j, args.enter
        )
        n_in += entered
        if label in catches:
            at = catches[label].caught
            label += f" (mouth: {f'step {at}' if at else 'no'})"
        print(f"{label:28s} {'yes' if entered else 'no':7s} {s_max:6.1f} {rem_min:8.1f} "
              f"{force:9.2f}")  # fmt: skip
    if plans:
        print(f"{n_in} of {len(plans)} manoeuvres entered the branch")
    if args.random:
        run_random(env, info, agent, s_j, args)


if __name__ == "__main__":
    main()
