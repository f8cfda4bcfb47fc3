"""Counts the project's functions (and the modules they live in) that loading a scenario and
building its Diagram call: every distinct code object of the installed package entered under
``sys.setprofile``, after one warm-up load and build (so caches and imports are done), module
bodies excluded. docs/architecture.md quotes its counts.

    .venv/bin/python benchmarks/call_trace.py paper_improved paper_synthetic [--list]
"""

import argparse
import sys
from pathlib import Path

from active_damping.process import configure_process

configure_process()

import active_damping  # noqa: E402
from active_damping.diagrams.builder import build_diagram  # noqa: E402
from active_damping.diagrams.scenario.schema import load_scenario  # noqa: E402

PACKAGE = str(Path(active_damping.__file__).resolve().parent.parent)
# Where the installed package's code lives (an editable install maps these folders in).
PARTS = tuple(f"{PACKAGE}/{part}/" for part in ("active_damping", "systems", "diagrams", "models"))


def _traced(call):
    """The project's code objects ``call()`` enters: {(file, line, name)}."""
    seen = set()

    def profile(frame, event, arg):
        if event == "call":
            code = frame.f_code
            if code.co_filename.startswith(PARTS) and code.co_name != "<module>":
                seen.add((code.co_filename, code.co_firstlineno, code.co_name))

    sys.setprofile(profile)
    try:
        result = call()
    finally:
        sys.setprofile(None)
    return result, seen


def _count(seen):
    named = {s for s in seen if not s[2].startswith("<")}
    modules = {s[0] for s in seen}
    return len(seen), len(named), len(modules)


def trace(name):
    build_diagram(load_scenario(name))  # warm-up
    scenario, loaded = _traced(lambda: load_scenario(name))
    _, built = _traced(lambda: build_diagram(scenario))
    return loaded, built


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="+")
    parser.add_argument("--list", action="store_true", help="print every function entered")
    args = parser.parse_args(argv)
    print("| scenario | load: functions (named) | modules | build: functions (named) | modules |")
    print("|---|---|---|---|---|")
    for name in args.scenarios:
        loaded, built = trace(name)
        lc, ln, lm = _count(loaded)
        bc, bn, bm = _count(built)
        print(f"| `{name}` | {lc} ({ln}) | {lm} | {bc} ({bn}) | {bm} |")
        if args.list:
            for label, seen in (("load", loaded), ("build", built)):
                for file, line, func in sorted(seen):
                    print(f"  {label} {Path(file).relative_to(PACKAGE)}:{line} {func}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
