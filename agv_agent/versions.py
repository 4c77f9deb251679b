"""Which wire protocol and which Zenoh a process speaks, and whether a world and an agent that
speak them can share a fleet.

The wire protocol is `protocol.SCHEMA_VERSION`: processes of different protocols cannot read
each other's messages, so the world refuses such an agent. Zenoh keeps its wire format within a
major version, so a different minor or patch release still connects, but it is not the
combination requirements.lock pins and tested: that is a warning. A different Zenoh major is
refused.
"""
from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass

from agv_agent import protocol

ZENOH_DISTRIBUTION = "eclipse-zenoh"


@dataclass(frozen=True)
class Versions:
    protocol: int
    zenoh: str

    def __str__(self) -> str:
        return f"wire protocol {self.protocol} with Zenoh {self.zenoh}"

    def as_dict(self) -> dict:
        return {"protocol": self.protocol, "zenoh": self.zenoh}


def local() -> Versions:
    return Versions(protocol.SCHEMA_VERSION, importlib.metadata.version(ZENOH_DISTRIBUTION))


def _major(version: str) -> str:
    return version.split(".", 1)[0]


def verdict(world: Versions, agent: Versions) -> tuple[str, str] | None:
    """("refuse", line) when the agent cannot join this world, ("warn", line) when it can but
    the two differ, None when they match. The line names both sides' versions."""
    line = f"the agent speaks {agent}, the world {world}"
    if world.protocol != agent.protocol or _major(world.zenoh) != _major(agent.zenoh):
        return "refuse", (f"{line}: incompatible; install the same agv-fleet release "
                          "(requirements.lock) on every host")
    if world != agent:
        return "warn", (f"{line}: compatible, but not the pinned combination; install "
                        "requirements.lock on every host")
    return None
