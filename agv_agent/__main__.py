"""`python -m agv_agent`: the same as the `agv-agent` command (agv_agent.cli)."""
import sys

from agv_agent.cli import main

sys.exit(main())
