"""Offscreen frames of a MuJoCo env and their video file, fast enough for a CPU machine.

MuJoCo's software OpenGL (OSMesa or Mesa's EGL on llvmpipe) spends most of a frame on the 4096-pixel shadow
map and the multisampling: without them a 240 x 160 frame of the quadruped took ~35 ms on a loaded 2-core machine
instead of ~400 ms. Videos are H.264 MP4 (libx264's ``ultrafast`` preset, ``faststart`` so that the browser
plays it while it loads) or VP8 WebM, written with imageio's ffmpeg plugin (``imageio-ffmpeg`` ships the
binary).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["OffscreenCamera", "write_video", "GL_HELP"]

GL_HELP = (
    "MuJoCo could not open an offscreen OpenGL context: on a machine without a display set MUJOCO_GL=osmesa "
    "(Debian: apt-get install libosmesa6) or MUJOCO_GL=egl (libegl1, libegl-mesa0) before starting"
)

_FFMPEG = {
    "mp4": {"codec": "libx264", "ffmpeg_params": ["-preset", "ultrafast", "-movflags", "+faststart"]},
    "webm": {"codec": "libvpx", "ffmpeg_params": ["-deadline", "realtime", "-cpu-used", "8", "-b:v", "1M"]},
}


class OffscreenCamera:
    """
    Render an env's MuJoCo scene through its camera, with the shadows, reflections and multisampling off, and
    lines across the floor every ``tick`` metres from where the trial started (red): the floor has no texture
    and the camera follows the robot, so the lines passing by are what shows the rater how fast it goes.

    :param env: the unwrapped MuJoCo env (has ``model``, ``data`` and ``CAMERA``, the camera's name)
    :param width: frame width (pixels, even)
    :param height: frame height (pixels, even)
    :param tick: distance between the floor's lines (m); 0: none
    :raises RuntimeError: when no OpenGL context can be made (with what to install or set)
    """

    def __init__(self, env: Any, width: int = 320, height: int = 240, tick: float = 0.1) -> None:
        import mujoco

        if int(width) < 16 or int(height) < 16 or int(width) % 2 or int(height) % 2:
            raise ValueError(f"width and height must be even numbers of pixels >= 16, got {width} x {height}")
        self._mujoco, self.env, self.tick = mujoco, env, float(tick)
        self.camera = getattr(env, "CAMERA", "") or -1
        self.origin = np.zeros(2)
        env.model.vis.quality.offsamples = 0
        try:
            self.renderer = mujoco.Renderer(env.model, height=int(height), width=int(width))
        except Exception as e:  # GL loader errors differ by backend (ImportError, mujoco.FatalError, RuntimeError)
            raise RuntimeError(f"{GL_HELP} ({type(e).__name__}: {e})") from None

    def mark_start(self) -> None:
        """The trial starts here: the red line goes under the robot's root body (call after the env's reset)."""
        self._mujoco.mj_kinematics(self.env.model, self.env.data)
        self.origin = self.env.data.xpos[1][:2].copy()

    def render(self) -> np.ndarray:
        """The scene now, an ``(height, width, 3)`` uint8 image."""
        flags = self._mujoco.mjtRndFlag
        self.renderer.update_scene(self.env.data, camera=self.camera)
        scene = self.renderer.scene
        scene.flags[flags.mjRND_SHADOW] = 0
        scene.flags[flags.mjRND_REFLECTION] = 0
        if self.tick > 0:
            self._floor_lines(scene)
        return self.renderer.render()

    def _floor_lines(self, scene: Any) -> None:
        mujoco = self._mujoco
        x = float(self.env.data.xpos[1][0])
        first = int(np.floor((x - self.origin[0]) / self.tick)) - 12
        for k in range(first, first + 25):
            if scene.ngeom >= scene.maxgeom:
                return
            rgba = np.array([0.85, 0.1, 0.1, 1.0] if k == 0 else [0.25, 0.25, 0.3, 1.0], dtype=np.float32)
            pos = np.array([self.origin[0] + k * self.tick, self.origin[1], 0.0005])
            size = np.array([0.006 if k == 0 else 0.003, 0.4, 0.0005])
            mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_BOX, size, pos, np.eye(3).ravel(), rgba)
            scene.ngeom += 1

    def close(self) -> None:
        self.renderer.close()


def write_video(frames: Sequence[np.ndarray], path: str, fps: float, video_format: str = "mp4") -> None:
    """
    Write frames as a video.

    :param frames: ``(height, width, 3)`` uint8 images
    :param path: the file to write
    :param fps: frames per second
    :param video_format: ``"mp4"`` (H.264) or ``"webm"`` (VP8)
    :raises RuntimeError: when imageio or its ffmpeg is missing (with the install command)
    """
    if video_format not in _FFMPEG:
        raise ValueError(f"video_format must be one of {sorted(_FFMPEG)}, got {video_format!r}")
    if not len(frames):
        raise ValueError("no frames to write")
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401  (the ffmpeg binary)
    except ImportError:
        raise RuntimeError("videos need imageio and imageio-ffmpeg: pip install 'sbx_fast[feedback]'") from None
    with imageio.get_writer(path, fps=fps, macro_block_size=2, pixelformat="yuv420p", **_FFMPEG[video_format]) as w:
        for frame in frames:
            w.append_data(np.asarray(frame))
