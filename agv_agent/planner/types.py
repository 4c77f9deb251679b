"""The planner's inputs and outputs: small dataclasses, so a critic test is three lines."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from agv_agent.mapping.grid import DistanceField
from agv_agent.protocol import MODES

# the modes a plan may have: the `mode` an AGV reports in its state message (agv_agent.protocol)
DRIVING, YIELDING, RETREATING, ARRIVED, STOPPED = MODES
STANDING_SPEED = 0.05    # a neighbour slower than this stands: paths go round it [m/s]


@dataclass(frozen=True)
class NeighbourState:
    """What this AGV knows of another one, from that AGV's last received state message."""

    id: str
    pose: tuple[float, float, float]          # x, y, theta (its own estimate)
    v: float
    w: float
    vd: tuple[float, float, float, float]     # V_d: v_lo, v_hi, w_lo, w_hi (eq 10)
    radius: float
    priority: int
    mode: str
    goal: tuple[float, float]
    age_s: float = 0.0                        # how old this information is now [s]
    rank: tuple[int, str] | None = None       # (priority, id) it gives way with, when it acts
                                              #   for a higher AGV it makes room for

    @property
    def precedence(self) -> tuple[int, str]:
        """(priority, id) this AGV acts with now: its own, or the AGV's it makes room for."""
        return self.rank if self.rank is not None else (self.priority, self.id)


@dataclass
class PlanContext:
    """Everything one planning cycle needs. Built by the runtime; no sessions, no I/O."""

    pose: np.ndarray                          # (3,) x, y, theta
    v: float                                  # current linear velocity
    w: float                                  # current angular velocity
    goal: np.ndarray                          # (2,)
    field: DistanceField                      # obstacle distance field of this AGV's map
    t: float = 0.0                            # sim time [s]
    dt: float = 0.1                           # control period [s]
    agent_id: str = ""
    priority: int = 0
    rank: tuple[int, str] | None = None       # this AGV's inherited (priority, id), if any
    neighbours: list[NeighbourState] = field(default_factory=list)
    comm_range: float = 6.0                   # r_c [m]
    sense_range: float = 2.5                  # r_s [m] (the camera range)
    want_scores: bool = False                 # fill Plan.scores (for the `plan` topic)
    goal_final: bool = True                   # goal is where it stops for good (not a spot
                                              #   it makes way to)

    @property
    def goal_distance(self) -> float:
        """Straight-line distance from the pose to the goal [m]."""
        return math.hypot(self.goal[0] - self.pose[0], self.goal[1] - self.pose[1])

    @property
    def precedence(self) -> tuple[int, str]:
        return self.rank if self.rank is not None else (self.priority, self.agent_id)


@dataclass(frozen=True)
class Choice:
    """How the DWA picked its sample, kept when the context asks for scores: what explains
    a choice (`agv-fleet trace`), never what makes it."""

    terms: dict[str, np.ndarray]              # critic -> weight x sigma-normalised score (S,),
                                              #   the terms the core summed
    admissible: np.ndarray                    # (S,) bool
    index: int                                # the sample driven
    by: str = "scores"                        # "scores", or the rule that overrode them:
                                              #   "escape" or "free way"


@dataclass
class Plan:
    v: float
    w: float
    trajectory: np.ndarray                    # (steps, 3) poses of the chosen sample
    mode: str = DRIVING
    vd: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)   # own V_d, published
    n_samples: int = 0
    n_admissible: int = 0
    rejected: dict[str, int] = field(default_factory=dict)   # constraint name -> samples cut
    scores: dict[str, np.ndarray] | None = None              # critic name -> raw per sample
    samples: np.ndarray | None = None                        # (S, 2) (v, w), with scores
    choice: Choice | None = None                             # how it was picked, with scores
    cuts: dict[str, np.ndarray] | None = None  # constraint name -> (S,) samples it cut, with
                                               #   scores (even when none was admissible)
    rank: tuple[int, str] | None = None       # the (priority, id) it acts with, when inherited
