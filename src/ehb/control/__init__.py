"""Controllers: the interface, PID channels, the eq-40 supervisor, the split range."""

from ehb.control.base import ChannelController, Controller, PedalInput, PwmCommand
from ehb.control.pid import PID, MotorPID, PIDSettings, ValvePI
from ehb.control.split import MotorValveController
from ehb.control.supervisor import HOLD, MOTOR, NO_DEAD_ZONE, VALVE, ErrorDeadZone

__all__ = ["HOLD", "MOTOR", "NO_DEAD_ZONE", "PID", "VALVE", "ChannelController", "Controller",
           "ErrorDeadZone", "MotorPID", "MotorValveController", "PIDSettings", "PedalInput",
           "PwmCommand", "ValvePI"]
