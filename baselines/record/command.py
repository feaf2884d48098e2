"""``cobot record TASK`` and ``cobot replay FILE``.

    cobot record unload --format mcap rerun          # out/record/unload_scripted_seed0.{mcap,rrd}
    cobot record navigation --policy learned --seconds 5 --video nav.gif
    cobot record grasp --policy runs/first --out /tmp/grasp.mcap
    cobot record navigation --cost 3 --steps 300     # env-steps/s with and without recording
    cobot replay out/record/unload_scripted_seed0.mcap --out unload.gif --max-frames 80
    cobot replay out/record/unload_scripted_seed0.mcap --out frame.png --at 60

``TASK`` is an evaluation row or a task (its first row: ``navigation`` flies 4 robots,
``navigation-1`` one); ``--policy`` is ``scripted``, ``learned`` (the shipped weights)
or the path of weights (a ``.safetensors`` file or a ``cobot train`` run directory),
looked up and checked as ``cobot evaluate`` does (:mod:`baselines.evaluate.plan`).
``--format mcap`` writes a ROS 2 bag (:mod:`baselines.record.ros_bag`, the ``ros``
extra), ``rerun`` an ``.rrd`` (:mod:`baselines.record.rerun_log`, the ``rerun`` extra).
``cobot replay`` draws a bag again (:mod:`baselines.record.replay`).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from baselines.common.args import field_values, positive_float, positive_int, seed_int
from baselines.record.formats import FORMATS, recorder, require_formats


def policy_entry(task: str, policy: str, seed: int, overrides: dict[str, Any]) -> Any:
    """The evaluation cell (:class:`baselines.evaluate.plan.Entry`) of ``task``'s row with
    ``policy`` (``scripted``, ``learned`` or a weights path), its config changed by
    ``overrides``."""
    from baselines.evaluate.plan import build_plan, rows_for
    from cobot_envs import registry

    rows = rows_for([task])
    row = next((r for r in rows if r[0] == task), rows[0])
    kind, weights = policy, None
    if policy not in ("scripted", "learned"):
        from baselines.evaluate.weights import resolve_weights

        kind, weights = "learned", resolve_weights(policy)
    (entry,) = build_plan([row], [kind], {row[0]: {kind: 1}}, seed, weights)
    if entry.status != "ok":
        raise ValueError(f"--policy {policy}: {entry.status}")
    entry.config.update(overrides)
    registry.make_task(entry.task, **entry.config)  # a bad --env field: its ValueError now
    return entry


def default_out(task: str, policy: str, seed: int) -> Path:
    """``out/record/<task>_<policy>_seed<seed>`` (no suffix)."""
    name = policy if policy in ("scripted", "learned") else Path(policy).stem
    return Path("out/record") / f"{task}_{name}_seed{seed}"


def run_record(args: argparse.Namespace) -> int:
    """Fly and record one episode (or measure the recording's cost with ``--cost``)."""
    from baselines.paper.demo import write_video
    from baselines.record.replay import draws, video_every
    from baselines.record.scene import fly
    from cobot_envs import registry

    formats = list(dict.fromkeys(args.format))
    require_formats("cobot record", formats)
    overrides = field_values(args.env)
    if args.seconds is not None:
        overrides["max_seconds"] = args.seconds
    entry = policy_entry(args.task, args.policy, args.seed, overrides)
    if args.cost:
        from baselines.record.cost import measure_cost, print_cost

        print_cost(measure_cost(entry, formats, args.seed, args.steps or 300, args.cost))
        return 0
    base = Path(args.out) if args.out else default_out(entry.row, args.policy, args.seed)
    if len(formats) > 1 and base.suffix in (".mcap", ".rrd"):
        base = base.with_suffix("")
    paths = [base if base.suffix == FORMATS[f][0] else base.with_suffix(FORMATS[f][0])
             for f in formats]
    video = Path(args.video) if args.video else None
    config = dict(entry.config)
    if video is not None:
        config.update(render_width=args.width, render_height=args.height)
    env = registry.parallel_env(entry.task, render_mode="rgb_array" if video else None, **config)
    policy = entry.spec.build(env)
    every = video_every(env.config.control_hz, args.fps, env.max_steps, args.max_frames)
    frames: list[Any] = []

    def draw(e: Any, index: int) -> None:
        if draws(index, every, not e.agents or index == args.steps):
            frames.append(e.render())

    recorders = [recorder(f, p) for f, p in zip(formats, paths, strict=True)]
    steps, info = fly(env, policy, args.seed, recorders, args.policy, config, args.steps,
                      draw if video else None)
    env.close()
    outcome = "success" if info.get("success") else (info.get("failure")
                                                     or info.get("truncation_reason") or "stopped")
    sim = float(info.get("time", 0.0))
    for p in paths:
        print(f"wrote {p} ({p.stat().st_size / 1e6:.2f} MB, {steps} steps, {sim:.1f} s simulated, "
              f"{outcome})")
    if video is not None:
        write_video(frames, video, args.playback)
        print(f"wrote {video} ({len(frames)} frames, {every} steps per frame, "
              f"{args.playback * every / env.config.control_hz:.1f}x real time)")
    return 0


def run_replay(args: argparse.Namespace) -> int:
    """Draw a recorded bag to a video."""
    from baselines.common.extras import require
    from baselines.paper.demo import write_video
    from baselines.record.replay import replay_frames

    path = Path(args.file)
    if path.suffix != ".mcap":
        raise ValueError(f"cobot replay reads .mcap bags of `cobot record`, got {str(path)!r}")
    require("cobot replay", *FORMATS["mcap"][1])
    out = Path(args.out) if args.out else path.with_suffix(".gif")
    if out.suffix.lower() not in (".gif", ".mp4", ".png"):
        raise ValueError(f"--out must end in .gif, .mp4 or .png, got {str(out)!r}")
    still = out.suffix.lower() == ".png"
    frames, summary = replay_frames(path, args.width, args.height, args.every, args.fps,
                                    args.max_frames, args.at if still else None)
    if still:  # the frame at --at (the trails drawn from the frames before it)
        from PIL import Image

        out.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(frames[-1]).save(out)
        print(f"wrote {out} (the frame at {summary['times'][-1]:.1f} s of {summary['task']})")
        return 0
    write_video(frames, out, args.playback)
    speed = args.playback * summary["every"] / summary["control_hz"]
    print(f"wrote {out} ({len(frames)} frames of {summary['task']}, {summary['steps']} steps, "
          f"{summary['simulated_seconds']:.1f} s simulated, {speed:.1f}x real time)")
    return 0


def _video_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--fps", type=positive_float, default=10.0,
                   help="frames per simulated second (default 10)")
    p.add_argument("--max-frames", type=positive_int, default=None,
                   help="at most this many frames over the episode (a time lapse)")
    p.add_argument("--playback", type=positive_float, default=10.0,
                   help="frames per second of the video (default 10)")
    p.add_argument("--width", type=positive_int, default=640, help="frame width (pixels)")
    p.add_argument("--height", type=positive_int, default=360, help="frame height (pixels)")


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``cobot record`` and ``cobot replay``."""
    p = sub.add_parser("record", help="fly one episode and record it as a ROS 2 bag or a Rerun file")
    p.add_argument("task", help="evaluation row or task (e.g. unload, navigation, navigation-1)")
    p.add_argument("--policy", default="scripted",
                   help="scripted, learned (shipped weights) or a weights path (default scripted)")
    p.add_argument("--format", nargs="+", default=["mcap"], choices=list(FORMATS),
                   help="mcap (ROS 2 bag) and/or rerun (.rrd) (default mcap)")
    p.add_argument("--out", default=None,
                   help="output file (suffix per format; default out/record/ROW_POLICY_seedSEED)")
    p.add_argument("--seed", type=seed_int, default=0, help="episode seed")
    p.add_argument("--seconds", type=positive_float, default=None, help="episode time limit (s)")
    p.add_argument("--steps", type=positive_int, default=None, help="stop after this many steps")
    p.add_argument("--env", action="append", metavar="FIELD=VALUE",
                   help="task config change, e.g. camera=rgb or n_robots=3")
    p.add_argument("--video", default=None,
                   help="also write the live overview video of the episode (.gif or .mp4)")
    p.add_argument("--cost", type=positive_int, default=None, metavar="PAIRS",
                   help="measure instead: env-steps/s without and with recording, PAIRS pairs")
    _video_args(p)
    p.set_defaults(func=run_record)
    r = sub.add_parser("replay", help="draw a recorded episode (.mcap) to a video")
    r.add_argument("file", help="a .mcap bag written by cobot record")
    r.add_argument("--out", default=None,
                   help="output .gif or .mp4 (default FILE.gif), or .png: one frame (--at)")
    r.add_argument("--at", type=float, default=None, metavar="SECONDS",
                   help="with --out x.png: the frame at this simulated time (default the last)")
    r.add_argument("--every", type=positive_int, default=None,
                   help="steps per frame (default: from --fps and --max-frames)")
    _video_args(r)
    r.set_defaults(func=run_replay)
