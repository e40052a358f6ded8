"""MAGIC: Modulated Asymmetric Games for Interactive Control. Core modules, one per paper concept."""

from lerobot_magic.runtime import quiet_known_warnings

quiet_known_warnings()  # only the warnings this project's own choices make harmless (runtime.py)
