"""An output folder that holds one whole run and never loses a file the project did not write.

A run writes its files into a staging folder inside the output folder, and only once all of them
are written moves them into place (:meth:`RunFolder.commit`), with SIGINT and SIGTERM held back for
the few renames, so an interrupted run leaves the earlier run's files as they were. The folder
keeps a manifest (``.active-damping-run.json``) of the files the last run wrote: those, and only
those, may be replaced or removed by the next run. A file of the same name that the manifest does
not list (a user's own ``force.png``) stops the run before it simulates. A folder belongs to the
command that wrote it (``run``, ``compare`` or ``sweep``, in the manifest, and known by the files
only that command writes): another command is refused there before it does anything, so the
outputs of two commands never mix.
"""

import hashlib
import json
import os
import shutil
import signal
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

MANIFEST = ".active-damping-run.json"
_STAGING_PREFIX = ".active-damping-staging-"


class OutputFolderError(OSError):
    """The output folder cannot take this run; the message says why in one line."""


@contextmanager
def signals_held():
    """SIGINT and SIGTERM that arrive during the block are held back and delivered after it, so
    that the block runs whole. (Python runs signal handlers in the main thread between bytecodes;
    here the handler only notes the signal.)"""
    held = []
    names = (signal.SIGINT, signal.SIGTERM)
    try:
        previous = {number: signal.signal(number, lambda number, frame: held.append(number))
                    for number in names}
    except ValueError:  # not the main thread: no handlers to change, run the block as it is
        yield
        return
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
        for number in held[:1]:
            signal.raise_signal(number)


# The files only one command writes: a folder that holds one is that command's.
COMMAND_FILES = {"run": ("metrics.json", "log.npz"),
                 "compare": ("comparison.json", "comparison.md"),
                 "sweep": ("results.jsonl", "sweep.yaml", "summary.md"),
                 "replay": ("replay.csv", "replay.npz")}


def _sha256(path: Path):
    """The file's SHA-256 (hex), or None where there is no file."""
    try:
        with open(path, "rb") as handle:
            return hashlib.file_digest(handle, "sha256").hexdigest()
    except FileNotFoundError:
        return None


class RunFolder:
    """The output folder ``path`` of the command ``command`` (``run``, ``compare`` or
    ``sweep``), which may write the files named ``names``."""

    def __init__(self, path, names, command="run"):
        if command not in COMMAND_FILES:
            raise ValueError(f"command must be one of {', '.join(COMMAND_FILES)}, got {command!r}")
        self.path = Path(path)
        self.names = tuple(names)
        self.command = command
        self.staging = None

    def _manifest(self) -> dict:
        try:
            manifest = json.loads((self.path / MANIFEST).read_text())
            return manifest if isinstance(manifest, dict) else {}
        except (OSError, ValueError):
            return {}

    def previous_files(self) -> set:
        """The files the last run into this folder wrote (from its manifest) and that are still
        as it wrote them: a file changed since (its hash not the recorded one) is the user's."""
        manifest = self._manifest()
        files = manifest.get("files", [])
        if not isinstance(files, list):
            return set()
        hashes = manifest.get("sha256", {})
        hashes = hashes if isinstance(hashes, dict) else {}
        return {name for name in files
                if name not in hashes or _sha256(self.path / name) in (hashes[name], None)}

    def owner(self):
        """The command whose outputs the folder holds, or None (a new or a user's folder)."""
        recorded = self._manifest().get("command")
        if recorded in COMMAND_FILES:
            return recorded
        for command, names in COMMAND_FILES.items():
            if any((self.path / name).exists() for name in names):
                return command
        return None

    def prepare(self) -> Path:
        """Checks that the folder can take the run and makes the staging folder; call before the
        run's work, so that a folder that cannot be written is found at once."""
        # The folders this run makes (the first that did not exist and those below it): an
        # interrupted or refused run removes them again, when it left them empty.
        missing = [folder for folder in [self.path, *self.path.parents] if not folder.exists()]
        self._created = missing[-1] if missing else None
        self._committed = False
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise OutputFolderError(f"--out {self.path}: cannot create the folder "
                                    f"({error.strerror})") from None
        owner = self.owner()
        if owner is not None and owner != self.command:
            raise OutputFolderError(
                f"--out {self.path}: holds the outputs of `active-damping {owner}`; give "
                f"`active-damping {self.command}` a folder of its own")
        ours = self.previous_files()
        foreign = [name for name in self.names
                   if (self.path / name).exists() and name not in ours]
        if foreign:
            recorded = self._manifest().get("files", [])
            edited = [name for name in foreign if isinstance(recorded, list) and name in recorded]
            what = (f"{', '.join(edited)}, changed since the run that wrote it" if edited else
                    f"{', '.join(foreign)}, which no earlier run wrote")
            raise OutputFolderError(
                f"--out {self.path}: holds {what}; choose another folder (a run never replaces "
                f"a file it did not write)")
        for stale in self.path.glob(_STAGING_PREFIX + "*"):
            shutil.rmtree(stale, ignore_errors=True)   # left by a run that was killed
        try:
            self.staging = Path(tempfile.mkdtemp(prefix=_STAGING_PREFIX, dir=self.path))
        except OSError as error:
            raise OutputFolderError(f"--out {self.path}: cannot write there "
                                    f"({error.strerror})") from None
        return self.staging

    def commit(self):
        """Moves the staged files into the folder and removes the earlier run's files this run
        did not write again; records the new manifest."""
        written = sorted(p.name for p in self.staging.iterdir() if p.name in self.names)
        unexpected = sorted(p.name for p in self.staging.iterdir() if p.name not in self.names)
        if unexpected:
            raise OutputFolderError(f"internal: a run wrote undeclared outputs {unexpected}")
        previous = self.previous_files()
        manifest = json.dumps({"command": self.command, "files": written,
                               "sha256": {name: _sha256(self.staging / name) for name in written},
                               "written": time.strftime("%Y-%m-%dT%H:%M:%S")})
        staged_manifest = self.staging / MANIFEST
        staged_manifest.write_text(manifest + "\n")
        with signals_held():
            for name in written:
                os.replace(self.staging / name, self.path / name)
            for name in sorted(previous - set(written)):
                if name in self.names:
                    (self.path / name).unlink(missing_ok=True)
            os.replace(staged_manifest, self.path / MANIFEST)
        self._committed = True
        self.abandon()
        return [self.path / name for name in written]

    def abandon(self):
        """Removes the staging folder (the folder keeps the earlier run); a folder this run made
        and left empty goes too."""
        if self.staging is not None:
            shutil.rmtree(self.staging, ignore_errors=True)
            self.staging = None
        created = getattr(self, "_created", None)
        if created is not None and not getattr(self, "_committed", False):
            folder = self.path
            while True:
                try:
                    folder.rmdir()          # only an empty folder
                except OSError:
                    break
                if folder == created:
                    break
                folder = folder.parent
            self._created = None
