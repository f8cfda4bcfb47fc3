"""``make docs``: the generated tables, drawings and figures of ``docs/``, made again from the code.

A table or a drawing of a page is generated when the line before it (blank lines between allowed)
says ``Made by `COMMAND```: the command runs from the repository root and its first Markdown table
(or fenced block) replaces the one that follows. ``Made by `COMMAND` (every table below)`` hands
the rest of the page to the command's output. The sweeps those commands read are run first, into
``out/docs/``, and the figures are copied from the runs that make them (``FIGURES``). Each
distinct command runs once. Nothing outside ``docs/`` and ``out/docs/`` is written.

    .venv/bin/python benchmarks/make_docs.py [--only PAGE ...] [--list] [--resume]

``--only`` regenerates the named pages (``faults``, ``robustness``, ...) and the figures they show;
``--list`` prints what would run; ``--resume`` lets the sweeps keep the runs they finished.
"""

import argparse
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[1]
DOCS = REPOSITORY / "docs"
CLI = ".venv/bin/active-damping"

# The sweeps the pages' commands read: (sweep file pattern, folder of their outputs).
SWEEPS = (("benchmarks/sweeps/fault_*.yaml", "out/docs/faults"),
          ("benchmarks/sweeps/without_force/fault_*.yaml", "out/docs/faults_without_force"),
          ("benchmarks/sweeps/two_phase/fault_*.yaml", "out/docs/faults_two_phase"),
          ("benchmarks/sweeps/mass_stiffness*.yaml", "out/docs/maps"))

# Figures: (the page that shows them, the command that makes them, [(made, copied to docs/)]).
FIGURES = (
    ("paper", f"{CLI} run paper --out out/docs/paper --quiet",
     [("out/docs/paper/positions.png", "figures/paper_positions.png"),
      ("out/docs/paper/force.png", "figures/paper_force.png"),
      ("out/docs/paper/vision.png", "figures/paper_vision.png")]),
    ("comparison", f"{CLI} compare paper_improved --out out/docs/comparison --seeds 10 --quiet",
     [("out/docs/comparison/comparison.png", "figures/comparison.png")]),
    ("robustness", ".venv/bin/python benchmarks/robustness_maps.py docs/figures/robustness_maps.png"
     " paper_improved=out/docs/maps/mass_stiffness paper=out/docs/maps/mass_stiffness_paper"
     " impedance=out/docs/maps/mass_stiffness_impedance", []),
)

MADE_BY = re.compile(r"^Made by `([^`]+)`(.*)$")


def blocks(text):
    """(line index of each ``Made by`` line, its command, whether it takes the rest of the page)."""
    for index, line in enumerate(text.split("\n")):
        match = MADE_BY.match(line)
        if match:
            yield index, match.group(1), "(every table below)" in match.group(2)


def generated_part(output: str, rest: bool) -> list[str]:
    """What of a command's output goes in the page: all of it (``rest``), else its first table or
    fenced block."""
    lines = output.rstrip("\n").split("\n")
    if rest:
        return lines
    for start, line in enumerate(lines):
        if line.startswith("|"):
            end = start
            while end < len(lines) and lines[end].startswith("|"):
                end += 1
            return lines[start:end]
        if line.startswith("```"):
            end = start + 1
            while end < len(lines) and not lines[end].startswith("```"):
                end += 1
            return lines[start:end + 1]
    raise RuntimeError(f"the command printed no table or fenced block:\n{output}")


def replace_blocks(text: str, outputs: dict) -> str:
    """The page with every generated part replaced by its command's output (``outputs``)."""
    lines = text.split("\n")
    for index, command, rest in reversed(list(blocks(text))):
        new = generated_part(outputs[command], rest)
        start = index + 1
        while start < len(lines) and not lines[start].strip():
            start += 1
        if rest:
            lines[start:] = new + [""]
            continue
        end = start
        if start < len(lines) and lines[start].startswith("```"):
            end = start + 1
            while end < len(lines) and not lines[end].startswith("```"):
                end += 1
            end += 1
        else:
            while end < len(lines) and lines[end].startswith("|"):
                end += 1
        lines[start:end] = new
    return "\n".join(lines)


def _run(command: str, capture=True) -> str:
    print(f"$ {command}", flush=True)
    done = subprocess.run(shlex.split(command), cwd=REPOSITORY, text=True,
                          stdout=subprocess.PIPE if capture else None)
    if done.returncode != 0:
        raise SystemExit(f"make_docs: {command!r} exited with {done.returncode}")
    return done.stdout or ""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="+", default=None, help="pages to regenerate")
    parser.add_argument("--list", action="store_true", help="print what would run, run nothing")
    parser.add_argument("--resume", action="store_true", help="keep the sweeps' finished runs")
    args = parser.parse_args(argv)
    pages = sorted(DOCS.glob("*.md"))
    if args.only:
        unknown = sorted(set(args.only) - {page.stem for page in pages})
        if unknown:
            parser.error(f"--only: no page {', '.join(unknown)} in docs/")
        pages = [page for page in pages if page.stem in args.only]
    commands = {command: None for page in pages for _, command, _ in blocks(page.read_text())}
    figures = [f for f in FIGURES if f[0] in {page.stem for page in pages}]
    needed = " ".join([*commands, *(command for _, command, _ in figures)])
    sweeps = [(path, f"{folder}/{path.stem}") for pattern, folder in SWEEPS
              for path in sorted(REPOSITORY.glob(pattern)) if folder in needed]
    plan = ([f"{CLI} sweep {path.relative_to(REPOSITORY)} --out {out} --quiet"
             + (" --resume" if args.resume else "") for path, out in sweeps]
            + [command for _, command, _ in figures] + list(commands))
    if args.list:
        print("\n".join(dict.fromkeys(plan)))
        return 0
    outputs = {}
    for command in dict.fromkeys(plan):
        outputs[command] = _run(command)
    for _, _, copies in figures:
        for made, target in copies:
            shutil.copyfile(REPOSITORY / made, DOCS / target)
    for page in pages:
        text = page.read_text()
        new = replace_blocks(text, outputs)
        if new != text:
            page.write_text(new)
            print(f"rewrote docs/{page.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
