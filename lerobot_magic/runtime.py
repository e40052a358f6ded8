"""What this machine renders and decodes with, and the warnings those choices make harmless.

- **Vulkan.** Without a GPU driver, `make test` unpacks Mesa's lavapipe into `.vulkan/` and
  `envs.maniskill.ensure_vulkan_icd` points Vulkan at it. SAPIEN then warns that it found no *system*
  libvulkan (it uses its bundled loader, which reads our ICD) and ManiSkill that the `sapien_cuda`
  render device has no CUDA (it falls back to the CPU device, which is the one we meant).
- **Video.** LeRobot records cameras as video and decodes with torchcodec when it loads, else pyav.
  torchcodec needs FFmpeg's shared libraries (4 to 8) on the system; where there are none, LeRobot's
  probe imports it and logs five OSError tracebacks before choosing pyav, whose wheel bundles FFmpeg.
  `video_backend()` makes the same choice without the import, and the project's datasets pass it.

`quiet_known_warnings()` (run when lerobot_magic is imported) drops exactly those three messages,
rewording LeRobot's into one line; `announce()` says once per run which sim backend, Vulkan driver
and video decoder are in use. Nothing else is filtered.
"""

from __future__ import annotations

import ctypes
import functools
import importlib.util
import logging
import os
import sys
import warnings

# torchcodec's FFmpeg majors and the libavutil soname each one links against
FFMPEG_AVUTIL = {4: "libavutil.so.56", 5: "libavutil.so.57", 6: "libavutil.so.58", 7: "libavutil.so.59",
                 8: "libavutil.so.60"}
ANNOUNCED = "LEROBOT_MAGIC_ANNOUNCED"  # set once said, so worker processes stay quiet


def ffmpeg_libraries() -> list[str]:
    """The libavutil sonames the dynamic loader finds (torchcodec's precondition)."""
    found = []
    for soname in FFMPEG_AVUTIL.values():
        try:
            ctypes.CDLL(soname)
            found.append(soname)
        except OSError:
            pass
    return found


@functools.cache
def video_backend() -> str:
    """'torchcodec' when it is installed and FFmpeg's shared libraries are there, else 'pyav'."""
    if importlib.util.find_spec("torchcodec") is not None and ffmpeg_libraries():
        return "torchcodec"
    return "pyav"


def vulkan_driver() -> str:
    icd = os.environ.get("VK_ICD_FILENAMES")
    if icd and icd.endswith(os.path.join(".vulkan", "lvp_icd.json")):
        return f"Mesa lavapipe on the CPU ({icd})"
    return f"ICD {icd}" if icd else "the system's Vulkan driver"


class _DropMessages(logging.Filter):
    """Drops records containing any of `fragments`; with `once`, the first becomes that line instead."""

    def __init__(self, fragments: tuple[str, ...], once: str | None = None):
        super().__init__()
        self.fragments, self.once, self.said = fragments, once, False

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        if not any(f in message for f in self.fragments):
            return True
        if self.once and not self.said:
            self.said = True
            record.msg, record.args, record.levelno, record.levelname = self.once, (), logging.INFO, "INFO"
            return True
        return False


_LOG_FILTERS = {
    # ManiSkill's logger is named "mani_skill " (with the space, mani_skill/utils/logging_utils.py)
    "mani_skill ": _DropMessages(('Requested to use render device "sapien_cuda", but CUDA device was not found',)),
    "lerobot.utils.import_utils": _DropMessages(
        ("'torchcodec' is installed but cannot be loaded",),
        once="torchcodec finds no FFmpeg libraries here: LeRobot decodes video with pyav (lerobot_magic/runtime.py)"),
}


def quiet_known_warnings() -> None:
    """Drop the three messages above (idempotent). Called on import and again right before ManiSkill is
    imported, since libraries imported in between may push their own warning filters in front."""
    warnings.filterwarnings("ignore", message="Failed to find system libvulkan", category=UserWarning)
    for name, drop in _LOG_FILTERS.items():
        logger = logging.getLogger(name)
        if drop not in logger.filters:
            logger.addFilter(drop)


def announce(sim_backend: str) -> None:
    """One line per run (not per worker process): the sim backend, Vulkan driver and video decoder."""
    if os.environ.get(ANNOUNCED):
        return
    os.environ[ANNOUNCED] = "1"
    print(f"lerobot_magic: ManiSkill on {sim_backend}, rendering with {vulkan_driver()}, video decoded with "
          f"{video_backend()}", file=sys.stderr, flush=True)
