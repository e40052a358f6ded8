"""Quiet, useful logs: video datasets decode with no traceback, env creation says once what it runs on,
and only the warnings the project's own choices make harmless are dropped."""

import logging
import os
import subprocess
import sys

from conftest import REPO_ROOT
from lerobot_magic.runtime import ANNOUNCED, _DropMessages, ffmpeg_libraries, video_backend

WRITE_AND_DECODE = """
import numpy as np, sys
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot_magic.runtime import video_backend
root = sys.argv[1]
features = {"observation.images.cam": {"dtype": "video", "shape": (32, 32, 3), "names": ["height", "width", "channels"]},
            "action": {"dtype": "float32", "shape": (2,), "names": None}}
ds = LeRobotDataset.create("local/video", fps=10, root=root, features=features, use_videos=True,
                           video_backend=video_backend())
for i in range(12):
    ds.add_frame({"observation.images.cam": np.full((32, 32, 3), 20 * i, np.uint8), "action": np.zeros(2, np.float32),
                  "task": "t"})
ds.save_episode()
ds.finalize()
back = LeRobotDataset("local/video", root=root, video_backend=video_backend())
print("decoded", float(back[5]["observation.images.cam"].mean()) * 255, video_backend())
"""


def run_python(code: str, *args: str) -> subprocess.CompletedProcess:
    """A fresh interpreter, as a user's command would start (nothing said or chosen yet)."""
    env = {k: v for k, v in os.environ.items() if k not in ("VK_ICD_FILENAMES", ANNOUNCED)}
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=300,
                          cwd=REPO_ROOT, env={**env, "HF_HUB_OFFLINE": "1"})


def test_a_video_dataset_decodes_without_a_traceback(tmp_path):
    proc = run_python(WRITE_AND_DECODE, str(tmp_path / "video"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    _, value, backend = proc.stdout.split()
    assert abs(float(value) - 100) < 4  # frame 5 was filled with 100 (the codec is lossy)
    assert backend == video_backend() == ("torchcodec" if ffmpeg_libraries() else "pyav")
    assert "Traceback" not in proc.stderr and "OSError" not in proc.stderr, proc.stderr[-3000:]


def test_env_creation_says_once_what_it_runs_on():
    proc = run_python("from lerobot_magic.envs.maniskill import make_maniskill_env\n"
                      "for _ in range(2):\n    env = make_maniskill_env('PickCube-v1'); env.reset(seed=0); env.close()\n")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stderr.count("lerobot_magic: ManiSkill on physx_cpu, rendering with") == 1, proc.stderr
    assert "Failed to find system libvulkan" not in proc.stderr and "sapien_cuda" not in proc.stderr, proc.stderr


def test_lerobots_decoder_probe_is_one_line_and_other_messages_pass():
    proc = run_python("import logging; logging.basicConfig(level=logging.INFO)\n"
                      "import lerobot_policy_magic\n"
                      "from lerobot.utils.import_utils import get_safe_default_video_backend as probe\n"
                      "print(probe(), probe())\n")
    assert proc.returncode == 0, proc.stderr[-3000:]
    if not ffmpeg_libraries():
        assert proc.stdout.split() == ["pyav", "pyav"]
        assert proc.stderr.count("torchcodec finds no FFmpeg libraries here") == 1, proc.stderr
        assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    drop = _DropMessages(("known noise",), once="said once")
    records = [logging.LogRecord("x", logging.WARNING, __file__, 1, msg, (), None)
               for msg in ("known noise 1", "known noise 2", "something else")]
    assert [drop.filter(r) for r in records] == [True, False, True]
    assert records[0].getMessage() == "said once" and records[2].getMessage() == "something else"
