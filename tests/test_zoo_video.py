"""``sbx-fast record-video`` of a MuJoCo env rendered offscreen: OSMesa on a machine without a GPU (Debian's
libosmesa6, which .ci/run installs), in a fresh process because MuJoCo picks its GL backend when imported.
(tests/test_cli.py records Pendulum-v1 in the default run.)"""

from __future__ import annotations

import ctypes.util
import os
import subprocess
import sys

import pytest

SCRIPT = """
import sys
from sbx_fast import SAC
from sbx_fast.cli import main
model = SAC("MlpPolicy", "InvertedPendulum-v5", seed=0, policy_kwargs=dict(net_arch=[8]), buffer_size=100)
model.save(sys.argv[1] + "/model.zip")
sys.exit(main(["record-video", "--model", sys.argv[1] + "/model.zip", "--algo", "sac", "--env", "InvertedPendulum-v5",
               "-n", "12", "-o", sys.argv[1]]))
"""


@pytest.mark.expensive
def test_record_video_of_mujoco_offscreen_with_osmesa(tmp_path):
    pytest.importorskip("mujoco")
    pytest.importorskip("imageio_ffmpeg")
    if ctypes.util.find_library("OSMesa") is None:
        pytest.skip("libOSMesa is not installed (Debian: apt-get install libosmesa6)")
    env = {**os.environ, "MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa", "JAX_PLATFORMS": "cpu"}
    result = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path)], env=env, capture_output=True, text=True,
                            timeout=300)  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    (video,) = tmp_path.glob("*.mp4")
    assert "12 frames" in result.stdout and video.stat().st_size > 1000
    import imageio

    frames = imageio.mimread(str(video))
    assert len(frames) == 12 and frames[0].shape[:2] == (480, 480) and frames[0].std() > 0  # a picture, not a blank
