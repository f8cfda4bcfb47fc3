"""The ``active-damping`` command (and ``python -m active_damping``): the process's settings
(:func:`active_damping.process.configure_process`), before anything imports numpy, then the command
line (:mod:`active_damping.diagrams.commands.cli`)."""

from active_damping.process import configure_process


def main(argv=None) -> int:
    configure_process()
    from active_damping.diagrams.commands.cli import main as command_line
    return command_line(argv)


if __name__ == "__main__":
    raise SystemExit(main())
