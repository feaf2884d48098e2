"""``cobot demo TASK``: a video of the scripted policy flying one seeded episode.

    cobot demo navigation                      # demo_navigation.gif
    cobot demo transport --out transport.mp4   # MP4 when imageio-ffmpeg is installed

Frames come from the env's ``rgb_array`` renderer (pybullet's tiny renderer,
headless), one every ``1 / fps`` simulated seconds; GIF is written with
Pillow, MP4 with imageio's ffmpeg plugin.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from baselines.common.args import positive_float, positive_int, seed_int
from cobot_envs import atomic


def record(task: str, seed: int = 0, fps: float = 10.0, max_seconds: float | None = None,
           width: int = 320, height: int = 240, variant: str | None = None,
           make_policy: Callable[[Any], Any] | None = None,
           on_step: Callable[[Any], None] | None = None,
           **config: Any) -> tuple[list[np.ndarray], dict[str, Any]]:
    """Frames of one episode and its final info.

    The policy is the task's scripted one (``variant``) unless ``make_policy``
    (``env -> policy with predict``) is given; ``on_step(env)`` is called after
    the reset and after every step (e.g. to log positions).
    """
    from agents.policies.registry import SCRIPTED_MODE, make_scripted
    from cobot_envs import registry

    config = {"action_mode": SCRIPTED_MODE[task], "render_width": width,
              "render_height": height, **config}
    if max_seconds is not None:
        config["max_seconds"] = max_seconds
    env = registry.parallel_env(task, render_mode="rgb_array", **config)
    policy = make_policy(env) if make_policy is not None else make_scripted(task, env, variant)
    obs, _ = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    if on_step is not None:
        on_step(env)
    every = max(1, int(round(env.config.control_hz / fps)))
    frames = [env.render()]
    info: dict[str, Any] = {}
    k = 0
    while env.agents:
        act, _ = policy.predict(obs)
        obs, _, _, _, infos = env.step(act)
        info = next(iter(infos.values()))
        if on_step is not None:
            on_step(env)
        k += 1
        if k % every == 0 or not env.agents:
            frames.append(env.render())
    env.close()
    return frames, info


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
                          args.variant)
    write_video(frames, out, args.fps)
    outcome = "success" if info.get("success") else (info.get("failure")
                                                     or info.get("truncation_reason"))
    print(f"wrote {out} ({len(frames)} frames, {info.get('time', 0):.1f} s simulated, "
          f"{outcome})")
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
    p.add_argument("--width", type=positive_int, default=320, help="frame width (pixels)")
    p.add_argument("--height", type=positive_int, default=240, help="frame height (pixels)")
    p.add_argument("--variant", default=None, help="scripted variant (transport: decentralised)")
    p.set_defaults(func=run)
