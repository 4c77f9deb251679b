"""Drive one AGV's brain by hand: the world's simulation core senses, the brain plans and
tracks, the world moves the AGV. No processes, no network: the same steps a lockstep run takes.

    python examples/01_brain_on_a_scenario.py [SCENARIO]      (default: pillar, one AGV)
"""
import sys

from agv_agent import protocol
from agv_agent.brain import AgentBrain
from world_sim.scenario import agent_config, load_scenario
from world_sim.sim import WorldSim


def wire(msg_type, fields):
    """A message as its receiver decodes it (msgpack and the schema check, both ways)."""
    return protocol.decode(msg_type, protocol.encode(msg_type, **fields))


def main(scenario="pillar"):
    sc = load_scenario(scenario)
    agv = sc.agents[0].id
    world = WorldSim(sc)
    config = agent_config(sc, agv)            # what the world's config queryable answers
    config["world"]["mode"] = "lockstep"
    brain = AgentBrain(wire("config", config))
    world.begin()
    while not world.finished():
        sense = wire("sense", world.sense(agv, {}))   # {}: this AGV hears nobody
        out = brain.step(sense, neighbours=[])
        world.command(agv, out.v, out.w)
        world.step()
        if sense["tick"] % 20 == 0:
            x, y, _ = out.state["pose"]
            print(f"t={sense['t']:5.1f} s  {agv} at ({x:5.2f}, {y:5.2f})  "
                  f"v={out.v:4.2f} m/s  mode={out.state['mode']}")
    print(f"{agv}: {world.status(agv)} at t={world.t:.1f} s ({world.finished()})")
    return world.status(agv)


if __name__ == "__main__":
    main(*sys.argv[1:2])
