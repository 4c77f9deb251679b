"""Read a recorded fleet.mcap with the plain `mcap` library: the channels, and every AGV's
states and the world's events, decoded with plain msgpack (msgspec's, no schema).

    python examples/03_read_fleet_mcap.py runs/demo/fleet.mcap

Each channel is one key (`agv/fleet/agv1/state`, ...); its schema is the message type's JSON
Schema; the log time is sim time. Field meanings: docs/protocol.md.
"""
import sys
from collections import Counter

import msgspec
from mcap.reader import make_reader


def main(path):
    counts, last_state, events = Counter(), {}, []
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            counts[(channel.topic, schema.name if schema else "-")] += 1
            topic = channel.topic
            if topic.endswith("/state") or topic.endswith("/events"):
                msg = msgspec.msgpack.decode(message.data)
                if topic.endswith("/state"):
                    last_state[msg["id"]] = msg
                else:
                    events.append(msg)
    for (topic, schema), n in sorted(counts.items()):
        print(f"{n:7d}  {topic}  ({schema})")
    for agv, s in sorted(last_state.items()):
        x, y, _ = s["pose"]
        print(f"{agv}: last state at t={s['t']:.1f} s: ({x:.2f}, {y:.2f}), mode {s['mode']}")
    for e in events:
        print(f"event t={e['t']:6.1f} s  {e['kind']}  {e.get('a', '')} {e.get('b', '')}")
    return counts, last_state, events


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
