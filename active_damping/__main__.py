"""The ``active-damping`` command (and ``python -m active_damping``): the process's settings
(:func:`active_damping.process.configure_process`), before anything imports numpy, then the command
line (:mod:`active_damping.diagrams.commands.cli`)."""

import os
import signal
import sys

from active_damping.process import configure_process


def _interrupted_outside_the_command(signum, frame):
    # Ctrl-C (or SIGTERM) before the command line runs (nothing is written yet, and an interrupt
    # inside an extension module's import would surface as an ImportError) or after it returned
    # (its outputs are whole; the interpreter's shutdown would print "Exception ignored"): one
    # line, the exit status of the signal, at once.
    code = 130 if signum == signal.SIGINT else 143
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os.write(2, b"active-damping: interrupted\n")
    os._exit(code)


def main(argv=None) -> int:
    configure_process()
    signals = (signal.SIGINT, signal.SIGTERM)
    previous = {number: signal.signal(number, _interrupted_outside_the_command)
                for number in signals}
    try:
        from active_damping.diagrams.commands.cli import main as command_line
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
    try:
        code = command_line(argv)
        for number in signals:
            signal.signal(number, _interrupted_outside_the_command)
    except KeyboardInterrupt as error:
        # Between the command's own handlers and its return (it says so itself inside them).
        terminated = type(error).__name__ == "Terminated"
        os.write(2, f"active-damping: {'terminated' if terminated else 'interrupted'}\n".encode())
        code = 143 if terminated else 130
    # The command's outputs are whole and its pools closed: the process ends here, with its
    # code, not through the interpreter's shutdown, which would meet a late Ctrl-C with its
    # default handler (a silent death by the signal) or an "Exception ignored".
    _end(code)


def _end(code):
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


if __name__ == "__main__":
    raise SystemExit(main())
