"""A drawing of a scenario's built Diagram, as a Mermaid flowchart: every system of the top
level, grouped by the package that defines it (the paper's blocks), and every connection, labelled
with the signal (the output port's name). The systems a part adds to the diagram itself (its
Drake primitives, named ``part_*``: see ``active_damping.systems.parts``) are drawn as one box,
the part. The drawing is read off the Diagram itself (``Diagram.connection_map``), so it shows
what the builder wires, not what a page says it does.

    .venv/bin/python benchmarks/architecture_drawing.py [SCENARIO]
"""

import argparse
import re

from active_damping.diagrams.builder import build_diagram
from active_damping.diagrams.scenario.schema import load_scenario

# The package of a system's class -> the group it is drawn in.
GROUPS = {
    "active_damping.systems.plant": "plant",
    "active_damping.systems.arm": "arm",
    "active_damping.systems.sensing": "sensing",
    "active_damping.systems.estimation": "estimation",
    "active_damping.systems.control": "control",
}
# Systems that only record what the others do.
LEFT_OUT = {"logged_signals", "log"}
# The parts that add their systems to the diagram itself (their names' prefix), and their group.
PARTS = {"environment": "plant", "contact": "plant", "tool_double_integrator": "plant",
         "force_sensor": "sensing",
         "position_sensor": "sensing", "controller": "control", "supervisor": "control",
         "tool_normal_state": "arm", "tool_contact_force": "arm"}
# Output names of Drake's primitives that say nothing of the signal (y0, y1, ...).
ANONYMOUS = re.compile(r"y\d*$")


def part_of(name: str):
    """The part a system belongs to (the longest part name it starts with), or None."""
    matches = [part for part in PARTS if name == part or name.startswith(part + "_")]
    return max(matches, key=len) if matches else None


def group_of(system) -> str:
    module = type(system).__module__
    for package, group in GROUPS.items():
        if module.startswith(package):
            return group
    return "Drake" if module.startswith("pydrake") else "other"


def drawing(name: str) -> str:
    built = build_diagram(load_scenario(name))
    try:
        systems = [s for s in built.diagram.GetSystems() if s.get_name() not in LEFT_OUT]
        # Each system drawn as itself or as its part.
        box = {s.get_name(): part_of(s.get_name()) or s.get_name() for s in systems}
        boxes = list(dict.fromkeys(box.values()))
        ids = {name: f"s{index}" for index, name in enumerate(boxes)}
        groups = {}
        for system in systems:
            name = box[system.get_name()]
            group = PARTS.get(name) or group_of(system)
            groups.setdefault(group, [])
            if name not in groups[group]:
                groups[group].append(name)
        lines = ["```mermaid", "flowchart LR"]
        for group, members in groups.items():
            lines.append(f"  subgraph {group}")
            for name in members:
                lines.append(f"    {ids[name]}[\"{name}\"]")
            lines.append("  end")
        edges = set()
        for (to_system, _), (from_system, output) in built.diagram.connection_map().items():
            if to_system.get_name() in LEFT_OUT or from_system.get_name() in LEFT_OUT:
                continue
            source, target = box[from_system.get_name()], box[to_system.get_name()]
            if source == target:
                continue
            signal = from_system.get_output_port(output).get_name()
            edges.add((ids[source], "" if ANONYMOUS.match(signal) else signal, ids[target]))
        for source, signal, target in sorted(edges):
            lines.append(f"  {source} -- {signal} --> {target}" if signal
                         else f"  {source} --> {target}")
        lines.append("```")
        return "\n".join(lines)
    finally:
        built.close()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="paper")
    print(drawing(parser.parse_args().scenario))


if __name__ == "__main__":
    main()
