"""A drawing of a scenario's built Diagram, as a Mermaid flowchart: every system of the top
level, grouped by the package that defines it (the paper's blocks), and every connection, labelled
with the signal (the output port's name). The drawing is read off the Diagram itself
(``Diagram.connection_map``), so it shows what the builder wires, not what a page says it does.

    .venv/bin/python benchmarks/architecture_drawing.py [SCENARIO]
"""

import argparse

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
        ids = {s.get_name(): f"s{index}" for index, s in enumerate(systems)}
        lines = ["```mermaid", "flowchart LR"]
        by_group = {}
        for system in systems:
            by_group.setdefault(group_of(system), []).append(system)
        for group, members in by_group.items():
            lines.append(f"  subgraph {group}")
            for system in members:
                lines.append(f"    {ids[system.get_name()]}[\"{system.get_name()}\"]")
            lines.append("  end")
        edges = set()
        for (to_system, _), (from_system, output) in built.diagram.connection_map().items():
            if to_system.get_name() in LEFT_OUT or from_system.get_name() in LEFT_OUT:
                continue
            signal = from_system.get_output_port(output).get_name()
            edges.add((ids[from_system.get_name()], signal, ids[to_system.get_name()]))
        for source, signal, target in sorted(edges):
            lines.append(f"  {source} -- {signal} --> {target}")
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
