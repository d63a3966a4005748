"""The pure ALLIANCE decision core: no I/O, time only from arguments."""

from alliance_net.core.broadcast import BroadcastSchedule
from alliance_net.core.learning import Knowledge, Learner, LearningParams, task_time
from alliance_net.core.motivation import LearnedRates, MotivationCore
from alliance_net.core.params import (
    BehaviorSetParams,
    Extensions,
    RobotParams,
    TeammateParams,
    robot_params,
    validate,
)
from alliance_net.core.trace import EndReason, RateKind, SetTrace, TickTrace

__all__ = [
    "BehaviorSetParams",
    "BroadcastSchedule",
    "EndReason",
    "Extensions",
    "Knowledge",
    "LearnedRates",
    "Learner",
    "LearningParams",
    "MotivationCore",
    "RateKind",
    "RobotParams",
    "SetTrace",
    "TeammateParams",
    "TickTrace",
    "robot_params",
    "task_time",
    "validate",
]
