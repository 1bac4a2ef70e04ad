"""Render a short rollout of an elastic robot to a GIF or MP4, headless, so that a person can see the gait.

    python examples/render_rollout.py                                   # the quadruped, random actions
    python examples/render_rollout.py --model sac_quadruped.zip --out trot.gif
    python examples/render_rollout.py --env sbx_fast/TendonNeck-v0 --model sac_neck.zip --out neck.mp4

Rendering needs an OpenGL context without a display: ``MUJOCO_GL=egl`` (a GPU's driver) or
``MUJOCO_GL=osmesa`` (software; on Debian ``apt-get install libosmesa6``). The script picks egl when
``MUJOCO_GL`` is unset. MP4 needs ``imageio[ffmpeg]``; GIF needs only Pillow (or imageio).
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import sbx_fast.envs  # noqa: E402,F401  (registers the ids)


def write(frames: list[np.ndarray], path: str, fps: int) -> None:
    try:
        import imageio.v2 as imageio

        if path.endswith(".gif"):
            imageio.mimsave(path, frames, duration=1000 / fps, loop=0)
        else:
            imageio.mimsave(path, frames, fps=fps)
    except ImportError:
        if not path.endswith(".gif"):
            raise SystemExit("MP4 output needs imageio[ffmpeg]; use --out something.gif") from None
        from PIL import Image

        images = [Image.fromarray(frame) for frame in frames]
        images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--env", default="sbx_fast/ElasticQuadruped-v0")
    parser.add_argument("--model", default=None, help="a saved SAC model (.zip); random actions without one")
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--out", default="rollout.gif")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    env = gym.make(args.env, render_mode="rgb_array")
    fps = env.metadata["render_fps"]
    if args.model:
        from sbx_fast import SAC

        model = SAC.load(args.model)

        def policy(obs):
            return model.predict(obs, deterministic=True)[0]
    else:
        env.action_space.seed(args.seed)

        def policy(obs):
            return env.action_space.sample()

    obs, _ = env.reset(seed=args.seed)
    frames = [env.render()]
    for _ in range(int(args.seconds * fps)):
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        frames.append(env.render())
        if terminated or truncated:
            obs, _ = env.reset()
    env.close()
    write(frames, args.out, fps)
    print(f"wrote {len(frames)} frames ({frames[0].shape[1]}x{frames[0].shape[0]}) to {args.out}")


if __name__ == "__main__":
    main()
