"""``cobot estimate``: reproduce the paper's Fig. 8 (loads x excitation trajectories).

Example::

    cobot estimate --loads 5 --trajectories 5 --seed 0 --out runs/fig8

writes ``runs/fig8/results.json`` (settings, load acceptance rate, designs,
one record per estimate with true and estimated parameters, percent and
absolute errors, cond(W), selected n, wall times, plus a summary per
objective with the linearised error floor and the mass bias) and
``runs/fig8/fig8.png`` (percent-error distributions of mass, inertia and CoM
offset). ``--objectives j1 a_optimal`` designs trajectories with each
objective and estimates the same loads with them, for comparison.

Tracking modes (``--tracking``):

* ``perfect``: exact tracking, exact wrenches, noisy pose; no simulator.
* ``nmpc``: the loaded robot flies the excitation in the pybullet world with
  the NMPC on the robot-only model (the paper's setting), 20 Hz, physics at
  ``--physics-hz`` (300), measurements at ``--sample-hz``
  (:class:`agents.estimation.pybullet_tracking.PybulletTracking`).
* ``pd``: the same with PD + SO(3) at 50 Hz.

With a pybullet tracker the loads must be realisable as robot + load; paper
draws that are not (nearly all of them for the 6 kg CoBot, see
:mod:`agents.estimation.pybullet_tracking`) are replaced by CTB-like boxes of
the draw's load mass, and ``results.json`` lists the source of each load.
``--workers 2`` runs estimates in two processes (set
``OPENBLAS_NUM_THREADS=1``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from agents.estimation.estimator import EstimatorConfig
from agents.estimation.excitation import (
    OBJECTIVES,
    ExcitationBounds,
    ExcitationConfig,
    design_excitation,
)
from agents.estimation.load_bodies import draw_pybullet_loads
from agents.estimation.loads_paper import sample_ctb_loads, sample_paper_loads
from agents.estimation.processing import DEFAULT_SAMPLE_HZ
from agents.estimation.pybullet_tracking import PybulletTracking
from agents.estimation.study import PerfectTracking, TrackFn, run_estimation_study, summarise
from baselines.common.args import (
    HelpFormatter,
    non_negative_float,
    non_negative_int,
    positive_float,
    positive_int,
    seed_int,
)
from baselines.common.extras import require
from cobot_envs import atomic
from cobot_envs.robots.cobot import CobotModel

#: Tracking modes implemented (argparse choices).
TRACKERS: tuple[str, ...] = ("perfect", "pd", "nmpc")


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:  # type: ignore[type-arg]
    """Register the ``estimate`` sub-command.

    Args:
        subparsers: The object returned by ``ArgumentParser.add_subparsers``.

    Returns:
        The sub-command's parser (its ``func`` default is :func:`run`).
    """
    p = subparsers.add_parser("estimate", help="inertial parameter estimation study (Fig. 8)",
                              description=__doc__,
                              formatter_class=HelpFormatter)
    p.add_argument("--loads", type=positive_int, default=5, help="number of loads drawn")
    p.add_argument("--trajectories", type=positive_int, default=5, help="excitation designs per objective")
    p.add_argument("--seed", type=seed_int, default=0, help="seed of loads, designs and noise")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--tracking", choices=TRACKERS, default="perfect", help="how the robot flies")
    p.add_argument("--objectives", nargs="+", choices=OBJECTIVES, default=["j1"],
                   help="excitation objectives (j1 = the paper's eq. 26)")
    p.add_argument("--load-distribution", choices=("paper", "ctb"), default="paper",
                   help="where the loads are drawn from")
    p.add_argument("--ctb-type", choices=("0.5", "1.0", "2.0"), default="0.5",
                   help="CTB size (ctb loads)")
    p.add_argument("--period", type=positive_float, default=20.0, help="T_f in s")
    p.add_argument("--harmonics", type=positive_int, default=3, help="n_ref of the designs")
    p.add_argument("--n-end", type=positive_int, default=10, help="last harmonic count tried")
    p.add_argument("--cycles", type=positive_int, default=10, help="cycles C tracked")
    p.add_argument("--sample-hz", type=positive_float, default=DEFAULT_SAMPLE_HZ,
                   help="pose sampling rate (Hz); with white pose noise the "
                        "errors fall as 1/sqrt(rate); the paper's minimum is 50")
    p.add_argument("--pose-noise", type=non_negative_float, nargs=2, default=(0.05, 0.03),
                   metavar=("POS_M", "ATT_RAD"), help="pose noise std")
    p.add_argument("--restarts", type=positive_int, default=3, help="SLSQP starts per design")
    p.add_argument("--physics-hz", type=positive_int, default=300,
                   help="pybullet rate (pd/nmpc tracking); a multiple of the sample and "
                        "control rates")
    p.add_argument("--control-hz", type=positive_float, default=None,
                   help="controller rate (default: nmpc 20, pd 50)")
    p.add_argument("--workers", type=positive_int, default=1, help="parallel estimate processes")
    p.add_argument("--pose-bounds", type=float, nargs=6, default=None,
                   metavar=("X", "Y", "Z", "PHI", "THETA", "PSI"),
                   help="excitation pose half-ranges about the start (m, rad); default "
                        "ExcitationBounds' 0.4 m / 0.5 rad (the module is 8 m long in x, "
                        "2 m across)")
    p.add_argument("--refine-cycles", type=non_negative_int, default=0,
                   help="pd/nmpc: fly this many cycles first, estimate, and fly the C cycles "
                        "used with the estimated model (0 = off, the paper's single pass)")
    p.set_defaults(func=run)
    return p


def _tracker(args: argparse.Namespace, noise: tuple[float, ...]) -> TrackFn:
    if args.tracking == "perfect":
        return PerfectTracking(cycles=args.cycles, sample_hz=args.sample_hz, pose_noise_std=noise)
    if args.tracking in ("pd", "nmpc"):
        return PybulletTracking(controller=args.tracking, cycles=args.cycles,
                                sample_hz=args.sample_hz, pose_noise_std=noise,
                                physics_hz=getattr(args, "physics_hz", 300),
                                control_hz=getattr(args, "control_hz", None),
                                refine_cycles=getattr(args, "refine_cycles", 0))
    raise ValueError(f"--tracking must be one of {TRACKERS}, got {args.tracking!r}")


def _figure(summaries: dict[str, list[dict[str, object]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = (("mass_pct", "mass"), ("inertia_pct", "inertia (J about P_c)"),
              ("com_offset_pct", "CoM offset"))
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.8))
    names = list(summaries)
    for ax, (key, title) in zip(axes, groups, strict=True):
        data = [[r["errors"][key] for r in summaries[o] if r.get("errors")] for o in names]  # type: ignore[index]
        ax.boxplot(data, showfliers=False)
        for k, d in enumerate(data, start=1):
            ax.scatter(np.full(len(d), k) + np.linspace(-0.15, 0.15, len(d)), d, s=10, alpha=0.7)
        ax.set_xticks(range(1, len(names) + 1), names)
        ax.set_title(title)
        ax.set_ylabel("percent error")
        ax.grid(alpha=0.3)
    fig.suptitle("Percent estimation errors (eq. 29-30), loads x trajectories")
    fig.tight_layout()
    atomic.save_figure(fig, path, dpi=120)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    """``cobot estimate``: :func:`run_study`, exit status 0.

    Args:
        args: Parsed arguments of the ``estimate`` sub-command.

    Returns:
        0 (errors raise).
    """
    run_study(args)
    return 0


def run_study(args: argparse.Namespace) -> dict[str, object]:
    """Run the study and write ``results.json`` and ``fig8.png`` under ``args.out``.

    Args:
        args: Parsed arguments of the ``estimate`` sub-command.

    Returns:
        The summary per objective (also in the JSON).
    """
    from tqdm import tqdm

    if args.tracking == "nmpc":
        require("cobot estimate --tracking nmpc", "casadi")
    start = time.perf_counter()
    model = CobotModel()
    noise = (args.pose_noise[0],) * 3 + (args.pose_noise[1],) * 3
    rng = np.random.default_rng([args.seed, 1])
    load_info: dict[str, object] = {}
    if args.tracking != "perfect":
        loads, load_info = draw_pybullet_loads(args.loads, model, rng, args.load_distribution,
                                               args.ctb_type)
        acceptance = float(load_info["acceptance_rate"])  # type: ignore[arg-type]
    elif args.load_distribution == "paper":
        loads, acceptance = sample_paper_loads(args.loads, rng)
    else:
        loads, acceptance = sample_ctb_loads(args.loads, model, rng, args.ctb_type), 1.0
    pose_bounds = getattr(args, "pose_bounds", None)
    bounds = (ExcitationBounds.for_model(model) if pose_bounds is None else
              ExcitationBounds.for_model(model, pose=tuple(pose_bounds)))
    track = _tracker(args, noise)
    est_cfg = EstimatorConfig(n_ref=args.harmonics, n_end=max(args.n_end, args.harmonics),
                              pose_noise_std=noise)
    designs: list[dict[str, object]] = []
    records: dict[str, list[dict[str, object]]] = {}
    for obj in args.objectives:
        bar = tqdm(total=args.trajectories, unit="design",
                   desc=f"cobot estimate: designing excitations ({obj})")
        trajs = []
        for k in range(args.trajectories):
            d = design_excitation(ExcitationConfig(
                period=args.period, n_harmonics=args.harmonics, objective=obj,
                restarts=args.restarts, seed=args.seed * 100 + k, pose_noise_std=noise,
                sample_hz=args.sample_hz, cycles=args.cycles), bounds)
            trajs.append(d.trajectory)
            designs.append({"objective": obj, "index": k, "cond_w": d.cond_w,
                            "objective_value": d.objective, "bound_ratio": d.bound_ratio,
                            "rest_violation": d.rest_violation, "wall_time_s": d.wall_time_s,
                            "trajectory": d.trajectory.as_dict()})
            bar.update(1)
            bar.set_postfix(cond_w=f"{d.cond_w:.3g}")
        bar.close()
        est_bar = tqdm(total=len(loads) * len(trajs), unit="estimate",
                       desc=f"cobot estimate: {obj}, {args.tracking} tracking")
        records[obj] = run_estimation_study(loads, trajs, track, model, est_cfg, seed=args.seed,
                                            workers=getattr(args, "workers", 1),
                                            on_done=lambda _rec, b=est_bar: b.update(1))
        est_bar.close()
    summaries = {o: summarise(r) for o, r in records.items()}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    estimates = [{"objective": o, **{k: v for k, v in r.items() if k != "floor_samples"}}
                 for o, rs in records.items() for r in rs]
    result = {
        "settings": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()
                     if k != "func"},
        "load_acceptance_rate": acceptance,
        "load_sources": load_info.get("sources", ["paper" if args.load_distribution == "paper"
                                                  else "ctb"] * len(loads)),
        "load_realisation": {k: v for k, v in load_info.items() if k != "sources"},
        "bounds": {"pose": bounds.pose, "velocity": bounds.velocity,
                   "acceleration": bounds.acceleration},
        "designs": designs,
        "summary": summaries,
        "estimates": estimates,
        "wall_time_s": time.perf_counter() - start,
    }
    atomic.write_json(out / "results.json", result, indent=1, default=_json_default)
    _figure(records, out / "fig8.png")
    return summaries


def _json_default(obj: object) -> object:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, tuple):
        return list(obj)
    raise TypeError(f"not JSON serialisable: {type(obj)}")


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry point: ``python -m baselines.paper.fig8_estimate estimate --out DIR``."""
    from baselines.common.args import Parser

    parser = Parser(prog="cobot")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
