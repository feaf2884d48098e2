"""Studies that fly the loaded robot in pybullet: model-based control with the estimate, weak points.

* :func:`model_based_control`: tracking RMS of the loaded robot with the
  robot-only model, with the model estimated by Algorithm 1 (NMPC tracking,
  paper noise) and with the true model, for PD + SO(3) and NMPC.
* :func:`weak_points`: the paper's weak points measured: error vs the number
  of cycles, vs the noise level, with a start-up transient (detected or not)
  and with actuator saturation; :func:`weak_points_markdown` formats the table.

The pybullet runs are noise-free (controllers get the true state); pose noise
is added afterwards at each level from a seeded generator, so one simulation
serves every noise level and every cycle count (a record truncated to its
first C cycles is exactly what a C-cycle run gives).

Command line (``OPENBLAS_NUM_THREADS=1`` recommended)::

    python -m agents.estimation.pybullet_study control --seed 0
    python -m agents.estimation.pybullet_study weak-points --loads 3 --workers 2
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from agents.estimation.estimator import EstimatorConfig, estimate_inertial_parameters
from agents.estimation.excitation import ExcitationConfig, design_excitation
from agents.estimation.fourier import FourierTrajectory
from agents.estimation.load_bodies import draw_pybullet_loads
from agents.estimation.params import InertialParams
from agents.estimation.pybullet_tracking import PybulletTracking
from agents.estimation.study import PAPER_POSE_NOISE
from cobot_envs import atomic
from cobot_envs.robots.cobot import CobotModel


def _track(task: tuple) -> tuple:
    """Run one tracking callback (module level for worker processes)."""
    tracker, traj, model, load, seed = task
    t, pose, wrench, sat = tracker(traj, model, load, seed)
    return t, pose, wrench, sat, dict(tracker.last_info)


def _map(fn, tasks: Sequence, workers: int) -> list:  # noqa: ANN001
    if workers <= 1 or len(tasks) <= 1:
        return [fn(t) for t in tasks]
    with ProcessPoolExecutor(max_workers=min(workers, len(tasks))) as pool:
        return list(pool.map(fn, tasks))


# ------------------------------------------------- model-based control with the estimate
def model_based_control(
    load: InertialParams | None = None,
    excitation: FourierTrajectory | None = None,
    validation: FourierTrajectory | None = None,
    *,
    seed: int = 0,
    cycles: int = 10,
    track_cycles: int = 2,
    model: CobotModel | None = None,
    workers: int = 1,
) -> dict[str, object]:
    """Tracking RMS with the robot-only, the estimated and the true model.

    1. The loaded robot tracks ``cycles`` periods of ``excitation`` with NMPC on
       the robot-only model; Algorithm 1 estimates the combined parameters
       from the noisy pose (paper noise) and ``A u``.
    2. The loaded robot tracks ``track_cycles`` periods of ``validation`` (a
       different trajectory) with PD + SO(3) and with NMPC, each with the
       robot-only model, the estimate and the truth. The RMS position and
       attitude errors are taken after the first period.

    PD + SO(3) with a model uses the combined mass and ``J_c``
    (:func:`agents.estimation.pybullet_tracking.pd_model_from_params`); it has no
    CoM-offset term, so part of the load's effect (``m p_off x a`` torque and
    the force to swing an off-centre CoM) stays with the feedback even with a
    perfect estimate. NMPC uses the full model (mass, ``p_off``, ``J_s``).

    Args:
        load: True combined parameters (default: the first load of
            :func:`draw_pybullet_loads` for ``seed``).
        excitation: Excitation trajectory (default: a J1 design, ``seed``).
        validation: Trajectory tracked in step 2 (default: a J1 design, ``seed + 1``).
        seed: Seed of the defaults and of the noise.
        cycles: Cycles of the excitation.
        track_cycles: Cycles of the validation trajectory.
        model: The robot.
        workers: Processes for the six tracking runs.

    Returns:
        ``{"estimate": {...errors...}, "tracking": {controller: {model: {...}}}}``.
    """
    model = model or CobotModel()
    if load is None:
        load = draw_pybullet_loads(1, model, np.random.default_rng([seed, 1]))[0][0]
    if excitation is None:
        excitation = design_excitation(ExcitationConfig(seed=seed, restarts=3)).trajectory
    if validation is None:
        validation = design_excitation(ExcitationConfig(seed=seed + 1, restarts=3)).trajectory
    t0 = time.perf_counter()
    track = PybulletTracking("nmpc", cycles=cycles)
    t, pose, wrench, sat = track(excitation, model, load, seed)
    res = estimate_inertial_parameters(
        t, pose, wrench, excitation.period,
        EstimatorConfig(n_ref=excitation.n_harmonics, pose_noise_std=PAPER_POSE_NOISE),
        truth=load)
    if res.params is None:
        raise RuntimeError(f"estimate failed: {res.consistency_issues}")
    estimate_s = time.perf_counter() - t0
    models = {"robot_only": None, "estimated": res.params, "true": load}
    tasks, keys = [], []
    for ctrl in ("pd", "nmpc"):
        for name, params in models.items():
            tasks.append((PybulletTracking(ctrl, cycles=track_cycles, pose_noise_std=(0.0,) * 6,
                                           controller_params=params),
                          validation, model, load, seed))
            keys.append((ctrl, name))
    outs = _map(_track, tasks, workers)
    tracking: dict[str, dict[str, dict[str, float]]] = {}
    for (ctrl, name), out in zip(keys, outs, strict=True):
        info = out[4]
        tracking.setdefault(ctrl, {})[name] = {
            k: float(info[k]) for k in ("rms_position_m", "rms_attitude_deg",
                                        "max_position_error_m", "saturated_fraction")}
    return {
        "load": load.as_dict(),
        "estimate": {"errors": res.errors, "n_selected": res.n_selected,
                     "saturated_fraction": sat, "wall_time_s": estimate_s},
        "tracking": tracking,
        "notes": "RMS after the first period of the validation trajectory; controllers get "
                 "the true state; PD + SO(3) with a model uses combined mass and J_c (no "
                 "CoM-offset term).",
    }


def model_based_control_markdown(result: dict[str, object]) -> str:
    """Markdown table of :func:`model_based_control`."""
    lines = ["| controller | model | RMS position (mm) | RMS attitude (deg) | "
             "max position (mm) | saturated |", "|---|---|---:|---:|---:|---:|"]
    for ctrl, rows in result["tracking"].items():  # type: ignore[union-attr]
        for name, r in rows.items():
            lines.append(f"| {'PD + SO(3)' if ctrl == 'pd' else 'NMPC'} | {name} | "
                         f"{1e3 * r['rms_position_m']:.2f} | {r['rms_attitude_deg']:.3f} | "
                         f"{1e3 * r['max_position_error_m']:.1f} | "
                         f"{100 * r['saturated_fraction']:.1f} % |")
    return "\n".join(lines)


# ------------------------------------------------------------ the paper's weak points
def _summarise_estimates(recs: list, label: str, n_cyc: int, level: float
                         ) -> dict[str, object]:
    ok = [(r, s) for r, s in recs if r.errors is not None]
    row: dict[str, object] = {"scenario": label, "cycles": n_cyc, "noise": level,
                              "estimates": len(recs), "with_numbers": len(ok),
                              "saturated_pct": 100 * float(np.median([s for _, s in recs]))}
    if not ok:
        row["issues"] = sorted({i for r, _ in recs for i in r.consistency_issues})[:3]
        return row
    errs = {k: np.array([r.errors[k] for r, _ in ok]) for k in ok[0][0].errors}
    row.update({f"median_{k}": float(np.median(v)) for k, v in errs.items()
                if k != "mass_signed"})
    row["cycles_used"] = float(np.median([r.cycles_used for r, _ in ok]))
    row["physical_pct"] = 100.0 * float(np.mean([r.physical for r, _ in ok]))
    row["floor_pct"] = {k: float(np.median([r.floor_percent[k] for r, _ in ok]))
                        for k in ("mass", "inertia", "com_offset")}
    sig = errs["mass_signed"]
    row["mass_bias_kg"] = float(np.mean(sig))
    row["mass_bias_stderr_kg"] = (float(np.std(sig, ddof=1) / np.sqrt(len(sig)))
                                  if len(sig) > 1 else float("nan"))
    row["n_selected"] = sorted({int(r.n_selected) for r, _ in ok})
    return row


def weak_points(
    n_loads: int = 3,
    seed: int = 0,
    *,
    controller: str = "nmpc",
    cycles: int = 10,
    noise_draws: int = 4,
    noise_levels: Sequence[float] = (0.0, 0.5, 1.0, 2.0),
    cycle_counts: Sequence[int] = (1, 2, 3, 5, 10),
    transient_offset: tuple[float, float] = (0.3, 0.5),
    saturation_ctb: str = "2.0",
    workers: int = 1,
    model: CobotModel | None = None,
) -> list[dict[str, object]]:
    """Error vs cycles, vs noise, with a transient and with saturation (pybullet).

    One J1 excitation (T_f = 20 s, n = 3, seed ``100 seed``), ``cycles``
    periods flown with ``controller`` on the robot-only model, three scenarios
    of ``n_loads`` loads each:

    * ``nominal``: the study's loads (:func:`draw_pybullet_loads`, paper
      distribution with CTB substitutes), start at rest on the reference;
    * ``transient``: the same loads, start ``transient_offset`` (m, rad) off the
      reference; estimated with transient detection (default) and with it
      disabled (every cycle averaged);
    * ``saturation``: heavy CTB-like boxes (``saturation_ctb``, about 28 kg
      with the robot for "2.0"): the robot-only NMPC saturates about a quarter
      of its commands and loses the reference by centimetres. The
      identifiability threshold is relaxed there (``max_relative_std=1e9``: its
      default absolute scales are those of the paper's loads), so that numbers
      come out; ``physical_pct`` says how many are physically possible.

    Rows: nominal at every ``cycle_counts`` x ``noise_levels`` (multiples of the
    paper's 0.05 m / 0.03 rad); the other scenarios at ``cycles`` with noise 0
    and 1. Each noisy row pools ``n_loads x noise_draws`` estimates
    (independent draws added to the noise-free simulated pose; noise-free rows
    one per load).

    Returns:
        Rows with ``scenario``, ``cycles``, ``noise``, ``estimates``,
        ``cycles_used``, ``saturated_pct``, medians of percent and absolute
        errors, ``physical_pct``, the median linearised floor, the mass bias
        and the median tracking RMS of the scenario.
    """
    model = model or CobotModel()
    loads, _ = draw_pybullet_loads(n_loads, model, np.random.default_rng([seed, 1]))
    heavy, _ = draw_pybullet_loads(n_loads, model, np.random.default_rng([seed, 2]), "ctb",
                                   saturation_ctb)
    traj = design_excitation(ExcitationConfig(seed=seed * 100, restarts=3)).trajectory
    scenarios = {"nominal": ((0.0, 0.0), loads), "transient": (transient_offset, loads),
                 "saturation": ((0.0, 0.0), heavy)}
    tasks, keys = [], []
    for name, (offset, lds) in scenarios.items():
        for i, load in enumerate(lds):
            tracker = PybulletTracking(controller, cycles=cycles, pose_noise_std=(0.0,) * 6,
                                       start_offset=offset)
            tasks.append((tracker, traj, model, load, seed * 1000 + i))
            keys.append((name, i))
    sims = dict(zip(keys, _map(_track, tasks, workers), strict=True))
    noise = np.asarray(PAPER_POSE_NOISE)

    def row(name: str, n_cyc: int, level: float, label: str,
            config: EstimatorConfig) -> dict[str, object]:
        recs = []
        for i, load in enumerate(scenarios[name][1]):
            t, pose, wrench, sat, _ = sims[(name, i)]
            n = round(traj.period / (t[1] - t[0])) * n_cyc
            for d in range(1 if level == 0.0 else noise_draws):
                rng = np.random.default_rng([seed, i, d, n_cyc, round(level * 1000)])
                noisy = pose[:n] + rng.standard_normal((n, 6)) * (level * noise)
                cfg = dataclasses.replace(config, pose_noise_std=tuple(level * noise))
                recs.append((estimate_inertial_parameters(t[:n], noisy, wrench[:n],
                                                          traj.period, cfg, truth=load), sat))
        out = _summarise_estimates(recs, label, n_cyc, level)
        infos = [sims[(name, i)][4] for i in range(len(scenarios[name][1]))]
        out["tracking_rms_position_mm"] = 1e3 * float(np.median([f["rms_position_m"]
                                                                 for f in infos]))
        out["tracking_rms_attitude_deg"] = float(np.median([f["rms_attitude_deg"]
                                                            for f in infos]))
        out["tracking_first_cycle_rms_mm"] = 1e3 * float(np.median(
            [f["rms_position_first_cycle_m"] for f in infos]))
        return out

    base = EstimatorConfig(n_ref=3, n_end=10)
    rows = [row("nominal", c, lv, "nominal", base) for lv in noise_levels for c in cycle_counts]
    no_detect = dataclasses.replace(base, transient_factor=1e12)
    relaxed = dataclasses.replace(base, max_relative_std=1e9)
    start = (f"start {transient_offset[0]:g} m, "
             f"{np.degrees(transient_offset[1]):.0f} deg off")
    for lv in (0.0, 1.0):
        rows.append(row("transient", cycles, lv, f"transient ({start}), detected", base))
        rows.append(row("transient", cycles, lv, f"transient ({start}), not detected",
                        no_detect))
        rows.append(row("saturation", cycles, lv, f"saturation (CTB {saturation_ctb})",
                        relaxed))
    return rows


def weak_points_markdown(rows: Sequence[dict[str, object]]) -> str:
    """Markdown table of :func:`weak_points`."""
    lines = ["| scenario | C | noise (x paper) | tracking RMS: cycle 1 mm; later mm / deg | "
             "saturated | cycles used | mass % | inertia % | CoM % | "
             "floor mass / inertia / CoM % | physical | mass bias (g) |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|"]
    for r in rows:
        trk = (f"{r['tracking_first_cycle_rms_mm']:.1f}; {r['tracking_rms_position_mm']:.1f} / "
               f"{r['tracking_rms_attitude_deg']:.2f}"
               if "tracking_rms_position_mm" in r else "-")
        head = f"| {r['scenario']} | {r['cycles']} | {r['noise']:g} | {trk} | "
        if "median_mass_pct" not in r:
            lines.append(head + f"{r.get('saturated_pct', float('nan')):.1f} % | - | "
                         "no estimate | | | | | |")
            continue
        fl = r["floor_pct"]
        bias = (f"{1e3 * r['mass_bias_kg']:+.0f} +- {1e3 * r['mass_bias_stderr_kg']:.0f}"
                if np.isfinite(r["mass_bias_stderr_kg"]) else f"{1e3 * r['mass_bias_kg']:+.0f}")
        lines.append(
            head + f"{r['saturated_pct']:.1f} % | {r['cycles_used']:g} | "
            f"{r['median_mass_pct']:.3f} | {r['median_inertia_pct']:.2f} | "
            f"{r['median_com_offset_pct']:.2f} | "
            f"{fl['mass']:.3f} / {fl['inertia']:.2f} / {fl['com_offset']:.2f} | "  # type: ignore[index]
            f"{r.get('physical_pct', 100.0):.0f} % | {bias} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """CLI: ``control`` (:func:`model_based_control`) or ``weak-points`` (:func:`weak_points`);
    prints JSON + Markdown."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("control")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--workers", type=int, default=1)
    w = sub.add_parser("weak-points")
    w.add_argument("--loads", type=int, default=3)
    w.add_argument("--seed", type=int, default=0)
    w.add_argument("--controller", choices=("nmpc", "pd"), default="nmpc")
    w.add_argument("--noise-draws", type=int, default=4)
    w.add_argument("--workers", type=int, default=1)
    for p in (c, w):
        p.add_argument("--json", type=str, default=None, help="also write the JSON here")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    if args.cmd == "control":
        result: object = model_based_control(seed=args.seed, workers=args.workers)
        table = model_based_control_markdown(result)  # type: ignore[arg-type]
    else:
        result = weak_points(args.loads, args.seed, controller=args.controller,
                             noise_draws=args.noise_draws, workers=args.workers)
        table = weak_points_markdown(result)  # type: ignore[arg-type]
    text = json.dumps(result, indent=1, default=float)
    if args.json:
        atomic.write_text(args.json, text)
    print(text)
    print()
    print(table)
    print(f"\nwall time {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
