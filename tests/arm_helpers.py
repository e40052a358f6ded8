"""A scripted person at a real arm's teleoperator, for the game on the fake UR3e: LeRobot's `Teleoperator`
interface (registered as `--teleop.type=scripted_person`, built by LeRobot's factory), the action layout of
its end-effector teleoperators (keyboard_ee, gamepad: delta_x/y/z in [-1, 1], gripper 0/1/2) and their
events (`is_intervention`, `success`). Nobody sits at this machine, so the person follows a script counted
in event reads: the game reads the events a fixed number of times per tick, so the script is deterministic."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.teleoperators.config import TeleoperatorConfig
from lerobot.teleoperators.teleoperator import Teleoperator


@TeleoperatorConfig.register_subclass("scripted_person")
@dataclass
class ScriptedPersonConfig(TeleoperatorConfig):
    intervene_from: int = 30  # event reads before the person grabs the arm ...
    intervene_for: int = 20  # ... and for how many reads they hold it
    success_at: int | None = None  # the read at which they press "success" (None: never)
    push: tuple[float, float, float] = (1.0, 0.0, -0.5)  # the deltas they hold while driving


class ScriptedPerson(Teleoperator):
    config_class = ScriptedPersonConfig
    name = "scripted_person"

    def __init__(self, config: ScriptedPersonConfig):
        super().__init__(config)
        self.config = config
        self.reads = 0
        self.actions = 0
        self.connected = False

    @property
    def action_features(self) -> dict:
        return {"dtype": "float32", "shape": (4,), "names": {"delta_x": 0, "delta_y": 1, "delta_z": 2, "gripper": 3}}

    @property
    def feedback_features(self) -> dict:
        return {}

    @property
    def is_connected(self) -> bool:
        return self.connected

    def connect(self, calibrate: bool = True) -> None:
        self.connected = True

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        pass

    def configure(self) -> None:
        pass

    def get_action(self) -> dict:
        self.actions += 1
        dx, dy, dz = self.config.push
        return {"delta_x": dx, "delta_y": dy, "delta_z": dz, "gripper": 0.0}  # 0: close

    def get_teleop_events(self) -> dict:
        c, k = self.config, self.reads
        self.reads += 1
        return {"is_intervention": c.intervene_from <= k < c.intervene_from + c.intervene_for,
                "success": c.success_at is not None and k == c.success_at,
                "terminate_episode": False, "rerecord_episode": False}

    def send_feedback(self, feedback: dict) -> None:
        pass

    def disconnect(self) -> None:
        self.connected = False
