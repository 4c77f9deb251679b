"""The locks agree with pyproject.toml: every dependency pinned, inside its declared range, at
the same version in the runtime lock (fleet hosts) and the dev lock (CI, `make`)."""
import tomllib
from pathlib import Path

from packaging.markers import Marker
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[2]


def pins(lock: Path) -> dict[str, Version]:
    """name -> version of the pins whose markers hold here (a universal lock has others)."""
    out = {}
    for line in lock.read_text().splitlines():
        if line and not line[0].isspace() and not line.startswith("#"):
            spec = line.rstrip(" \\")
            req, _, marker = spec.partition(" ; ")
            if marker and not Marker(marker).evaluate():
                continue
            name, version = req.split("==")
            out[canonicalize_name(name)] = Version(version)
    return out


def extra(project: dict, name: str) -> list[str]:
    """The requirements of an extra, with the project's own extras it names (`agv-fleet[x]`)
    replaced by theirs."""
    out = []
    for spec in project["optional-dependencies"][name]:
        req = Requirement(spec)
        if canonicalize_name(req.name) == canonicalize_name(project["name"]):
            for inner in sorted(req.extras):
                out += extra(project, inner)
        else:
            out.append(spec)
    return out


def test_every_dependency_is_pinned_within_its_range_and_both_locks_agree():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    runtime, dev = pins(ROOT / "requirements.lock"), pins(ROOT / "requirements-dev.lock")
    for spec, lock in [(s, runtime) for s in project["dependencies"]] + \
            [(s, dev) for s in extra(project, "dev")]:
        req = Requirement(spec)
        name = canonicalize_name(req.name)
        assert name in lock, f"{name} is not in the lock: run `make lock`"
        assert req.specifier.contains(lock[name], prereleases=True), \
            f"{name}=={lock[name]} is outside {req.specifier}: run `make lock`"
    assert {n: v for n, v in dev.items() if n in runtime} == runtime
    assert "pytest" not in runtime and "eclipse-zenoh" in runtime
    # a robot's install: none of the toolkit's viewer, recorder, plots or progress bars
    assert {"rerun-sdk", "matplotlib", "tqdm", "mcap", "foxglove-sdk", "pyrvo"}.isdisjoint(runtime)
    assert {"rerun-sdk", "matplotlib", "pyrvo", "import-linter"} <= set(dev)
