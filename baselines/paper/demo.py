"""``cobot demo TASK``: a video of the scripted policy flying one seeded episode.

    cobot demo navigation                      # demo_navigation.gif
    cobot demo transport --out transport.mp4   # MP4 when imageio-ffmpeg is installed
    cobot demo unload --fps 8 --max-frames 60  # the whole mission as a time lapse

Frames come from the env's ``rgb_array`` overview (:mod:`cobot_envs.envs.render_view`:
the station from outside, its near walls cut away; pybullet's tiny renderer, headless),
one every ``1 / fps`` simulated seconds; GIF is written with Pillow, MP4 with imageio's
ffmpeg plugin.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from baselines.common.args import positive_float, positive_int, seed_int
from cobot_envs import atomic


def record(task: str, seed: int = 0, fps: float = 10.0, max_seconds: float | None = None,
           width: int | None = None, height: int | None = None, variant: str | None = None,
           make_policy: Callable[[Any], Any] | None = None,
           on_step: Callable[[Any], None] | None = None, max_frames: int | None = None,
           render: bool = True, recorders: Sequence[Any] = (), policy_name: str = "scripted",
           **config: Any) -> tuple[list[np.ndarray], dict[str, Any]]:
    """Frames of one episode and its final info.

    The policy is the task's scripted one (``variant``) unless ``make_policy``
    (``env -> policy with predict``) is given; ``on_step(env)`` is called after
    the reset and after every step (e.g. to log positions). A frame is drawn every
    ``1 / fps`` simulated seconds and at the last step; with ``max_frames``, whenever more
    than twice that many are drawn the interval doubles and the frames off it are dropped
    (at most ``2 * max_frames``, evenly spaced: a time lapse). ``render=False`` draws
    none. ``recorders`` (:mod:`baselines.record`) record the episode (``policy_name`` in
    their header).
    """
    from agents.policies.registry import SCRIPTED_MODE, make_scripted
    from baselines.record.replay import video_every
    from baselines.record.scene import fly
    from cobot_envs import registry

    size = {k: v for k, v in (("render_width", width), ("render_height", height)) if v is not None}
    config = {"action_mode": SCRIPTED_MODE[task], **size, **config}
    if max_seconds is not None:
        config["max_seconds"] = max_seconds
    env = registry.parallel_env(task, render_mode="rgb_array" if render else None, **config)
    policy = make_policy(env) if make_policy is not None else make_scripted(task, env, variant)
    every = [video_every(env.config.control_hz, fps, env.max_steps, None)]
    drawn: list[tuple[int, np.ndarray]] = []

    def step(e: Any, k: int) -> None:
        if on_step is not None:
            on_step(e)
        if render and (k % every[0] == 0 or not e.agents):
            drawn.append((k, e.render()))
            if max_frames is not None and len(drawn) > 2 * max_frames:  # time lapse: sparser
                every[0] *= 2
                drawn[:] = [d for d in drawn if d[0] % every[0] == 0]

    _, info = fly(env, policy, seed, recorders, policy_name, config, on_step=step)
    env.close()
    return [f for _, f in drawn], info


def write_video(frames: list[np.ndarray], path: Path, fps: float) -> Path:
    """Write GIF (Pillow) or MP4 (imageio-ffmpeg); returns the path written."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".mp4":
        import imageio.v2 as imageio

        with atomic.atomic_path(path) as tmp, imageio.get_writer(tmp, format=path.suffix, fps=fps) as writer:
            for f in frames:
                writer.append_data(f)
        return path
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    with atomic.atomic_path(path) as tmp:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                       duration=int(1000 / fps), loop=0)
    return path


def run(args: argparse.Namespace) -> int:
    """Record and write the demo video (the writer's packages are checked first)."""
    from baselines.common.extras import require

    out = Path(args.out or f"demo_{args.task}.gif")
    if out.suffix.lower() not in (".gif", ".mp4"):
        raise ValueError(f"--out must end in .gif or .mp4, got {str(out)!r}")
    if out.suffix.lower() == ".mp4":
        require(f"cobot demo --out {out}", "imageio", "imageio_ffmpeg")
    frames, info = record(args.task, args.seed, args.fps, args.seconds, args.width, args.height,
                          args.variant, max_frames=args.max_frames)
    write_video(frames, out, args.fps)
    outcome = "success" if info.get("success") else (info.get("failure")
                                                     or info.get("truncation_reason"))
    sim = float(info.get("time", 0.0))
    print(f"wrote {out} ({len(frames)} frames at {args.fps:g} fps, {sim:.1f} s simulated: "
          f"{sim * args.fps / max(1, len(frames)):.1f}x real time, {outcome})")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``cobot demo``."""
    from cobot_envs.registry import TASKS

    p = sub.add_parser("demo", help="write a video of the scripted policy on a task")
    p.add_argument("task", choices=list(TASKS))
    p.add_argument("--out", default=None, help="output .gif or .mp4 (default demo_TASK.gif)")
    p.add_argument("--seed", type=seed_int, default=0, help="episode seed")
    p.add_argument("--fps", type=positive_float, default=10.0, help="frames per simulated second")
    p.add_argument("--seconds", type=positive_float, default=None, help="cap the episode length")
    p.add_argument("--width", type=positive_int, default=640, help="frame width (pixels)")
    p.add_argument("--height", type=positive_int, default=360, help="frame height (pixels)")
    p.add_argument("--variant", default=None, help="scripted variant (transport: decentralised)")
    p.add_argument("--max-frames", type=positive_int, default=None,
                   help="a time lapse of the whole episode in at most twice this many frames")
    p.set_defaults(func=run)
