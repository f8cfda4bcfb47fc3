"""What a new user hits: each bad input is one line naming what is wrong and exit status 2, never a
traceback; the folders of two commands never mix; a killed sweep's workers end with it."""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from active_damping.diagrams.commands.cli import main
from active_damping.diagrams.scenario.schema import ScenarioError, load_scenario

ROOT = Path(__file__).resolve().parents[1]
SHORT = ["--set", "simulation.duration=0.3", "--set", "simulation.approach_only=true", "--quiet"]


def refused(capsys, argv, *words):
    """``argv`` exits with 2 and one line on stderr holding every one of ``words``."""
    assert main(argv) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and error.startswith("active-damping: "), error
    for word in words:
        assert word in error, (word, error)
    return error


def write_sweep(folder, text, name="sweep.in.yaml"):
    path = folder / name
    path.write_text(text)
    return path


def test_a_scenario_file_that_is_not_utf8(tmp_path, capsys):
    path = tmp_path / "latin.yaml"
    path.write_bytes("base: ideal\ndescription: caf\xe9\n".encode("latin-1"))
    refused(capsys, ["run", str(path), "--out", str(tmp_path / "out")], "latin.yaml",
            "not UTF-8")


def test_a_sweep_whose_overrides_are_not_a_mapping(tmp_path, capsys):
    path = write_sweep(tmp_path, "scenario: ideal\noverrides: [1, 2]\ngrid:\n  seed: [0]\n")
    refused(capsys, ["sweep", str(path), "--out", str(tmp_path / "out")], "overrides",
            "expected a mapping")


@pytest.mark.parametrize("address", ["notanaddress", "tcp://127.0.0.1"])
def test_a_scheduler_that_is_not_an_address(tmp_path, capsys, address):
    path = write_sweep(tmp_path, "scenario: ideal\ngrid:\n  controller.k3: [20.0]\n")
    out = tmp_path / "out"
    refused(capsys, ["sweep", str(path), "--out", str(out), "--scheduler", address],
            "--scheduler", "not a scheduler address")
    assert not out.exists()


def test_a_sweep_refused_for_a_closed_port_writes_nothing(tmp_path, capsys):
    with socket.socket() as probe:     # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    path = write_sweep(tmp_path, "scenario: ideal\ngrid:\n  controller.k3: [20.0]\n")
    out = tmp_path / "out"
    refused(capsys, ["sweep", str(path), "--out", str(out), "--scheduler",
                     f"tcp://127.0.0.1:{port}"], "cannot connect")
    assert not out.exists() or list(out.iterdir()) == []


def test_a_grid_value_given_twice_and_a_key_in_both_overrides_and_grid(tmp_path, capsys):
    path = write_sweep(tmp_path, "scenario: ideal\ngrid:\n  controller.k3: [20.0, 20.0]\n")
    refused(capsys, ["sweep", str(path), "--out", str(tmp_path / "a")], "grid.controller.k3",
            "given twice")
    path = write_sweep(tmp_path, "scenario: ideal\noverrides:\n  controller.k3: 30.0\n"
                                 "grid:\n  controller.k3: [20.0, 25.0]\n")
    refused(capsys, ["sweep", str(path), "--out", str(tmp_path / "b")], "grid.controller.k3",
            "also in overrides")


def test_resume_needs_a_sweep_to_resume(tmp_path, capsys):
    path = write_sweep(tmp_path, "scenario: ideal\ngrid:\n  controller.k3: [20.0]\n")
    refused(capsys, ["sweep", str(path), "--out", str(tmp_path / "none"), "--resume"],
            "--resume", "no sweep to resume")
    assert not (tmp_path / "none").exists()


def test_compare_refuses_what_it_would_drop_or_repeat(tmp_path, capsys):
    out = str(tmp_path / "cmp")
    refused(capsys, ["compare", "ideal", "--out", out, "--set", "controller.type=impedance"],
            "controller.type", "--controllers")
    refused(capsys, ["compare", "ideal", "--out", out, "--controllers", "switched,switched"],
            "switched is given twice")
    refused(capsys, ["compare", "ideal", "--out", out, "--controllers", ""], "--controllers")
    assert not (tmp_path / "cmp").exists()


def test_the_folders_of_two_commands_never_mix(tmp_path, capsys):
    compared, ran = tmp_path / "compared", tmp_path / "ran"
    assert main(["compare", "paper_synthetic", "--out", str(compared), "--controllers",
                 "switched,force_regulation", *SHORT]) == 0
    assert main(["run", "paper_synthetic", "--out", str(ran), *SHORT]) == 0
    capsys.readouterr()
    before = {p.name: p.read_bytes() for p in compared.iterdir() if p.is_file()}
    refused(capsys, ["run", "paper_synthetic", "--out", str(compared), *SHORT],
            "outputs of `active-damping compare`", "a folder of its own")
    assert {p.name: p.read_bytes() for p in compared.iterdir() if p.is_file()} == before
    # The compare folder is not stuck: compare goes on writing there.
    assert main(["compare", "paper_synthetic", "--out", str(compared), "--controllers",
                 "switched", *SHORT]) == 0
    capsys.readouterr()
    refused(capsys, ["compare", "paper_synthetic", "--out", str(ran), *SHORT],
            "outputs of `active-damping run`")
    sweep = write_sweep(tmp_path, "scenario: ideal\noverrides:\n  simulation.duration: 0.3\n"
                                  "grid:\n  controller.k3: [20.0]\n")
    refused(capsys, ["sweep", str(sweep), "--out", str(ran)], "outputs of `active-damping run`")
    swept = tmp_path / "swept"
    assert main(["sweep", str(sweep), "--out", str(swept), "--workers", "1", "--quiet"]) == 0
    capsys.readouterr()
    refused(capsys, ["run", "ideal", "--out", str(swept), *SHORT],
            "outputs of `active-damping sweep`")


def test_a_missing_file_a_folder_and_a_missing_base_say_what_they_are(tmp_path):
    with pytest.raises(ScenarioError, match="no such file"):
        load_scenario(str(tmp_path / "nothing" / "here"))
    with pytest.raises(ScenarioError, match="is a folder, not a scenario file"):
        load_scenario(str(tmp_path))
    child = tmp_path / "child.yaml"
    child.write_text("base: no_such_base\n")
    with pytest.raises(ScenarioError, match=r"^child.yaml: base: no scenario named "
                                            r"'no_such_base'"):
        load_scenario(child)
    # A bare name is still a shipped scenario.
    assert load_scenario("ideal").name == "ideal"


def test_a_file_name_a_scenario_name_cannot_hold(tmp_path):
    path = tmp_path / "sp ace é.yaml"
    path.write_text("base: ideal\n")
    assert load_scenario(path).name == "sp_ace_é"


def _children(pid):
    # The process table, from Linux's /proc.
    children = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                children.append(int(entry.name))
    return children


def _alive(pid):
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_the_workers_of_a_killed_sweep_end_with_it(tmp_path):
    sweep = write_sweep(tmp_path, "scenario: ideal\noverrides:\n  simulation.duration: 30.0\n"
                                  "grid:\n  controller.k3: [16.0, 18.0, 20.0, 22.0]\n")
    process = subprocess.Popen(
        [sys.executable, "-m", "active_damping.diagrams.commands.cli", "sweep", str(sweep),
         "--out", str(tmp_path / "out"), "--workers", "2", "--quiet"], cwd=ROOT,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        workers = []
        while time.time() < deadline and len(workers) < 2:
            time.sleep(0.5)
            workers = [pid for pid in _children(process.pid)
                       if b"spawn" in (Path("/proc") / str(pid) / "cmdline").read_bytes()]
        assert len(workers) >= 2, "the sweep did not start its workers"
        others = [pid for pid in _children(process.pid) if pid not in workers]
        os.kill(process.pid, signal.SIGKILL)
        process.wait(timeout=10)
        deadline = time.time() + 10
        while time.time() < deadline and any(_alive(pid) for pid in workers + others):
            time.sleep(0.2)
        assert not [pid for pid in workers + others if _alive(pid)]
    finally:
        if process.poll() is None:
            process.kill()


def test_the_paper_scenarios_print_the_papers_figures_beside_their_own(tmp_path, capsys):
    assert main(["run", "paper_synthetic", "--out", str(tmp_path / "p"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "the paper's figures (Section V) beside this run's:" in out
    peak = next(line for line in out.splitlines() if "peak contact force" in line)
    assert "30-36 N" in peak and peak.endswith("missed")       # 39.3 N on this proxy
    assert "docs/paper.md" in out and "run paper_improved" in out
    assert main(["run", "ideal", "--out", str(tmp_path / "i"), "--quiet"]) == 0
    assert "the paper's figures" not in capsys.readouterr().out


def test_list_shows_the_scenarios_the_types_and_the_fault_fields_with_units(capsys):
    import dataclasses

    from active_damping.diagrams.scenario.documents import SCENARIO_DIRECTORY, variant_names
    from active_damping.diagrams.scenario.faults import FaultsConfig
    from active_damping.diagrams.scenario.schema import Scenario

    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for path in SCENARIO_DIRECTORY.glob("*.yaml"):
        line = next(line for line in out.splitlines() if line.split()[:1] == [path.stem])
        assert load_scenario(path.stem).description in line
    for kind in ("controller", "environment", "contact", "tool"):
        line = next(line for line in out.splitlines() if line.split()[:1] == [kind])
        assert line.split(None, 1)[1] == ", ".join(variant_names(Scenario, kind))
    for field in dataclasses.fields(FaultsConfig):
        line = next(line for line in out.splitlines() if line.split()[:1] == [field.name])
        assert "(" in line and ")" in line, line       # its unit


def test_one_clean_bar_that_ends_at_its_total(tmp_path, capsys, monkeypatch):
    import warnings
    # The bars are drawn in a terminal alone: the captured stream plays one.
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")      # a TqdmWarning (a clamped bar) fails the test
        assert main(["run", "paper_synthetic", "--out", str(tmp_path / "r")]) == 0
    frames = [f for f in capsys.readouterr().err.replace("\r", "\n").splitlines() if "s sim" in f]
    assert frames and frames[-1].startswith("100%") and "6.00/6.00 s sim" in frames[-1]
    assert all("<-" not in frame for frame in frames)
    assert main(["compare", "paper_synthetic", "--out", str(tmp_path / "c"), "--controllers",
                 "switched,force_regulation", "--set", "simulation.duration=0.3",
                 "--set", "simulation.approach_only=true"]) == 0
    frames = capsys.readouterr().err.replace("\r", "\n").splitlines()
    assert any("2/2 runs" in frame for frame in frames)


def test_a_fault_of_the_toolkit_is_one_line_not_a_traceback(tmp_path, capsys, monkeypatch):
    import active_damping.diagrams.commands.cli as cli

    def broken(args):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(cli, "run", broken)
    monkeypatch.delenv("ACTIVE_DAMPING_TRACEBACK", raising=False)
    assert main(["run", "ideal"]) == 1
    error = capsys.readouterr().err.strip()
    assert error.splitlines() == [error] and "internal error: ZeroDivisionError" in error
    monkeypatch.setenv("ACTIVE_DAMPING_TRACEBACK", "1")
    with pytest.raises(ZeroDivisionError):
        main(["run", "ideal"])


def test_compare_help_names_the_controllers_it_runs():
    from active_damping.diagrams.scenario.controllers import COMPARED
    output = subprocess.run([sys.executable, "-m", "active_damping", "compare", "--help"],
                            capture_output=True, text=True, check=True).stdout
    assert " ".join(output.split()).count(", ".join(COMPARED)) == 1


def test_a_paper_scenario_with_a_controller_without_a_desired_force_compares_what_it_has(tmp_path):
    # hover and full_state have no desired force: the paper's comparison says so, the run ends 0.
    result = subprocess.run(
        [sys.executable, "-m", "active_damping", "run", "paper_synthetic", "--out",
         str(tmp_path / "run"), "--set", "controller.type=hover", "--set",
         "simulation.duration=0.3", "--set", "simulation.approach_only=true"],
        capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert "internal error" not in result.stderr
    line = next(l for l in result.stdout.splitlines() if "desired force around the peak" in l)
    assert line.split()[-1] == "run" and " - " in line     # "not in this run", shown as "-"


def test_an_absurd_observer_history_is_refused_with_its_reason():
    with pytest.raises(ScenarioError, match=r"^sensing\.observer\.history: must be at most 10 s"):
        load_scenario("paper_synthetic", {"sensing.observer.history": 1e6})


@pytest.mark.parametrize("content, says", [
    ("npy", "is a single array (.npy)"), ("garbage", "not a numpy .npz archive")])
def test_a_replay_that_is_not_an_npz_gets_one_line_and_exit_2(tmp_path, content, says):
    import numpy as np
    path = tmp_path / ("errors.npy" if content == "npy" else "errors.npz")
    if content == "npy":
        np.save(path, np.zeros((3, 3)))
    else:
        path.write_bytes(b"this is not an archive at all")
    result = subprocess.run(
        [sys.executable, "-m", "active_damping", "run", "paper_synthetic", "--out",
         str(tmp_path / "run"), "--set", f"sensing.measurement.replay={path}", "--set",
         "simulation.duration=0.2", "--set", "simulation.approach_only=true"],
        capture_output=True, text=True)
    assert result.returncode == 2, result.stderr
    assert says in result.stderr and "internal error" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def _cli(*arguments):
    return subprocess.run([sys.executable, "-m", "active_damping", *arguments],
                          capture_output=True, text=True)


def test_an_empty_sweep_file_says_what_a_sweep_file_holds(tmp_path):
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text("")
    result = _cli("sweep", str(sweep), "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    assert "scenario:" in result.stderr and "base: paper" not in result.stderr


def test_a_folder_or_a_device_is_named_for_what_it_is(tmp_path):
    folder = _cli("sweep", str(tmp_path), "--out", str(tmp_path / "out"))
    assert folder.returncode == 2 and "is a folder" in folder.stderr
    device = _cli("run", "/dev/null", "--out", str(tmp_path / "run"))
    assert device.returncode == 2 and "not a regular file" in device.stderr


def test_a_diverged_run_exits_1_with_one_line_and_keeps_its_outputs(tmp_path, capsys):
    # Issue 29, item 4.
    out = tmp_path / "pushed"
    code = main(["run", "paper_synthetic", "--out", str(out), "--quiet",
                 "--set", "faults.push_force=1e9", "--set", "faults.push_time=0.1",
                 "--set", "simulation.duration=0.5", "--set", "simulation.approach_only=true"])
    assert code == 1
    errors = [line for line in capsys.readouterr().err.splitlines()
              if line.startswith("active-damping: diverged")]
    assert len(errors) == 1 and "left the sane envelope" in errors[0]
    assert (out / "metrics.json").is_file()


def test_a_start_outside_the_sane_envelope_is_bad_input(capsys):
    assert main(["run", "paper_synthetic", "--set", "environment.initial_state=[0.5,0]"]) == 2
    assert capsys.readouterr().err.strip().startswith(
        "active-damping: environment.initial_state: the box would start 0.5 m from rest")


def test_numpy_values_at_any_depth_are_plain_numbers():
    # Issue 29, item 15: what a notebook user has.
    scenario = load_scenario("paper_synthetic", {
        "controller": {"k3": np.float64(30)}, "faults.torque_limits": [np.int64(300), 300, 300],
        "environment.masses": np.array([12.0])})
    assert scenario.controller.k3 == 30.0 and type(scenario.controller.k3) is float
    assert scenario.faults.torque_limits == [300.0, 300.0, 300.0]
    assert scenario.environment.masses == [12.0]


def test_compare_quiet_prints_the_table_alone_and_warnings_go_to_stderr(tmp_path, capsys):
    # Issue 29, item 2.
    assert main(["compare", "paper_synthetic", "--out", str(tmp_path / "c"), "--quiet",
                 "--controllers", "switched,hover",
                 "--set", "simulation.duration=3.5"]) == 0
    captured = capsys.readouterr()
    assert all(line.startswith("|") for line in captured.out.splitlines() if line.strip())
    assert "outputs in" not in captured.out and "criterion" not in captured.out
    assert main(["compare", "paper_synthetic", "--out", str(tmp_path / "d"),
                 "--controllers", "hover", "--set", "simulation.duration=3.5"]) == 0
    captured = capsys.readouterr()
    assert "criterion" not in captured.out
    assert any(line.startswith("warning: hover seed") for line in captured.err.splitlines())


def test_no_progress_frames_in_a_log_file(tmp_path):
    # Issue 29, item 19: `make demo > log` gets no carriage-return frames.
    log = tmp_path / "log.txt"
    with open(log, "w") as handle:
        completed = subprocess.run(
            [sys.executable, "-m", "active_damping", "run", "paper_synthetic", "--out",
             str(tmp_path / "run"), "--set", "simulation.duration=0.5",
             "--set", "simulation.approach_only=true"], stdout=handle, stderr=subprocess.STDOUT)
    assert completed.returncode == 0
    assert "\r" not in log.read_text()


def test_a_refused_run_leaves_no_empty_folder_behind(tmp_path, capsys):
    # Issue 29, item 17: refused while building (the arm cannot reach its start).
    out = tmp_path / "new" / "run"
    assert main(["run", "paper_panda_synthetic", "--out", str(out),
                 "--set", "tool.initial_z3=-0.9"]) == 2
    assert "tool.initial_z3" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()
    # A folder that was there stays.
    kept = tmp_path / "kept"
    kept.mkdir()
    assert main(["run", "paper_panda_synthetic", "--out", str(kept),
                 "--set", "tool.initial_z3=-0.9"]) == 2
    assert kept.is_dir()


def test_every_printed_metric_has_its_unit_and_no_minus_zero():
    # Issue 29, item 16 and the extras: fractions in per cent, times in s, no "-0 mJ", the
    # stationary error's |value| not negative, the divergence's time as the table shows it.
    from active_damping.diagrams.scenario.criteria import failures, shown
    assert shown("energy_account_error", -8.0e-6) == "-0.0008%"
    assert shown("energy_removed_fraction", 0.9999) == "99.99%"
    assert shown("diverged_time", 0.0005) == "0.0005 s"
    assert shown("energy_removed_by_other_forces", -0.0) == "0 mJ"
    lines = failures({"diverged": True, "diverged_signal": "contact_force",
                      "diverged_time": 0.0005, "criteria": {"stationary_force_error": {
                          "limit": 1.0, "value": -4.586, "passed": False}}})
    assert lines[0].endswith("t = 0.0005 s")
    assert lines[1] == "criterion stationary_force_error: |value| 4.586 N beyond the limit 1 N"


def test_a_replay_file_is_read_beside_the_scenario_file_that_names_it(tmp_path, monkeypatch):
    # Issue 29, item 7: as base: is; the written scenario.yaml names it so that it runs from
    # anywhere.
    cell = tmp_path / "cell"
    cell.mkdir()
    np.savez(cell / "good.npz", frames=np.arange(5), errors=np.zeros((5, 3)))
    (cell / "mine.yaml").write_text("base: paper_synthetic\nsensing:\n  measurement:\n"
                                    "    replay: good.npz\nsimulation:\n  duration: 0.5\n"
                                    "  approach_only: true\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    scenario = load_scenario(str(cell / "mine.yaml"))
    assert Path(scenario.sensing.measurement.replay) == (cell / "good.npz").resolve()
    assert main(["run", str(cell / "mine.yaml"), "--out", str(tmp_path / "run"), "--quiet"]) == 0
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(tmp_path / "run" / "scenario.yaml"), "--out",
                 str(tmp_path / "again"), "--quiet"]) == 0


def test_a_users_own_results_file_is_not_resumed_as_a_sweep(tmp_path, capsys):
    # Issue 29, item 11.
    out = tmp_path / "mine"
    out.mkdir()
    (out / "results.jsonl").write_text('{"experiment": 1, "score": 0.5}\n')
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text("scenario: paper_synthetic\nseeds: 1\noverrides:\n  simulation.duration: 0.5\n"
                     "  simulation.approach_only: true\n")
    assert main(["sweep", str(sweep), "--out", str(out), "--resume", "--quiet"]) == 2
    assert "results.jsonl is not a sweep's" in capsys.readouterr().err
    assert (out / "results.jsonl").read_text() == '{"experiment": 1, "score": 0.5}\n'


@pytest.mark.parametrize("overrides, message", [
    ({"simulation.duration": 1e12}, "simulation.duration: must be at most 86400 s"),
    ({"controller.control_period": 1e9}, "controller.control_period: must not be longer than "
                                         "the run"),
    ({"simulation.accuracy": 2}, "simulation.accuracy: must be below 1"),
    ({"environment.masses": [1e300]}, "environment.masses[0]: must be at most 1e+06 kg"),
])
def test_absurd_magnitudes_are_refused_with_their_bound(overrides, message, capsys):
    # Issue 29: each bound with its reason, one line, exit 2.
    arguments = [item for key, value in overrides.items() for item in ("--set", f"{key}={value}")]
    assert main(["run", "paper_synthetic", *arguments]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("active-damping: " + message) and "\n" not in err


def test_numbers_read_as_a_user_means_them(tmp_path):
    # Issue 29's YAML 1.1 surprises: 010 is ten, 0x10 says its base, 1.0e9 is a number, in --set
    # and in files alike.
    from active_damping.diagrams.scenario.documents import parse_value, read_document
    assert load_scenario("paper_synthetic", {"seed": "010"}).seed == 10
    assert parse_value("0x10") == 16 and parse_value("1.0e9") == 1.0e9
    path = tmp_path / "sweep.yaml"
    path.write_text("scenario: paper_synthetic\noverrides:\n  simulation.accuracy: 1.0e-9\n"
                    "  seed: 010\n")
    document = read_document(path)
    assert document["overrides"] == {"simulation.accuracy": 1.0e-9, "seed": 10}


def test_a_sweep_of_too_many_runs_is_refused_at_once(tmp_path, capsys):
    # Issue 29, item 12: refused before any of it is planned, not silent for a minute.
    sweep = tmp_path / "huge.yaml"
    sweep.write_text("scenario: paper_synthetic\nseeds: 100000000000\n")
    started = time.perf_counter()
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "s"), "--quiet"]) == 2
    assert time.perf_counter() - started < 5.0
    assert "a sweep of 100,000,000,000 runs; at most 1,000,000" in capsys.readouterr().err


def test_a_run_ends_with_where_its_outputs_are(tmp_path):
    # Issue 29's extras: the criteria's warnings before the last line, which says where the
    # outputs are; paper_improved does not advertise itself.
    completed = subprocess.run(
        [sys.executable, "-m", "active_damping", "run", "paper_improved_synthetic", "--out",
         str(tmp_path / "run"), "--quiet", "--set", "simulation.duration=2.5",
         "--set", "simulation.approach_only=true"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = completed.stdout.strip().splitlines()
    assert lines[-1] == f"outputs in {tmp_path / 'run'}/"
    assert any(line.startswith("warning: criterion") for line in lines)
    assert not any("run paper_improved" in line for line in lines)


def test_a_tare_after_the_law_starts_is_blamed_on_its_start(capsys):
    assert main(["run", "paper_improved_synthetic", "--set", "sensing.force_tare.start=5"]) == 2
    assert capsys.readouterr().err.startswith(
        "active-damping: sensing.force_tare.start: must be before the damping law starts")


def test_a_file_the_user_edited_since_the_run_is_theirs(tmp_path, capsys):
    # Issue 29, item 18: the manifest records each file's hash.
    out = tmp_path / "run"
    arguments = ["run", "paper_synthetic", "--out", str(out), "--quiet",
                 "--set", "simulation.duration=0.5", "--set", "simulation.approach_only=true"]
    assert main(arguments) == 0
    (out / "metrics.json").write_text('{"my": "notes"}\n')
    capsys.readouterr()
    assert main(arguments) == 2
    assert "holds metrics.json, changed since the run that wrote it" in capsys.readouterr().err
    assert (out / "metrics.json").read_text() == '{"my": "notes"}\n'
    # Unchanged, the run's own files are replaced as before.
    (out / "metrics.json").unlink()
    assert main(arguments) == 0


def _interpreter_start():
    """How long this interpreter takes to start and end doing nothing (s, the slowest of 3):
    a Ctrl-C before it has started is the interpreter's, before any of the package runs."""
    times = []
    for _ in range(3):
        started = time.perf_counter()
        subprocess.run([sys.executable, "-c", "pass"], check=True)
        times.append(time.perf_counter() - started)
    return max(times)


@pytest.mark.parametrize("delay", ["first", 0.3, 0.8])
def test_ctrl_c_while_importing_exits_130_with_one_line(delay):
    # Issue 29, item 8. "first": as soon as the package's own code runs (the interpreter's start,
    # about 50 ms here, twice over, and the command's first import).
    if delay == "first":
        delay = 2.0 * _interpreter_start() + 0.02
    process = subprocess.Popen([sys.executable, "-m", "active_damping", "list"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=60)
    if process.returncode == 0:
        return          # it had finished already: nothing to interrupt
    assert process.returncode == 130, err
    assert err.strip().splitlines() == ["active-damping: interrupted"], err


def test_ctrl_c_after_a_sweep_printed_its_summary_is_one_line_or_nothing(tmp_path):
    # Issue 29, item 9: never "Exception ignored", never a traceback or a silent death.
    sweep = tmp_path / "small.yaml"
    sweep.write_text("scenario: paper_synthetic\nseeds: 2\noverrides:\n"
                     "  simulation.duration: 0.3\n  simulation.approach_only: true\n")
    process = subprocess.Popen(
        [sys.executable, "-u", "-m", "active_damping", "sweep", str(sweep), "--out",
         str(tmp_path / "s"), "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True)
    for line in process.stdout:
        if " runs: " in line:
            process.send_signal(signal.SIGINT)
            break
    _, err = process.communicate(timeout=60)
    assert process.returncode in (0, 130), err
    assert err.strip() in ("", "active-damping: interrupted"), err


def _dies_on(value):
    # A task that kills the process running it, as the kernel's out-of-memory killer or kill -9
    # would, when given "die".
    if value == "die":
        os.kill(os.getpid(), signal.SIGKILL)
    return value


def test_a_dead_worker_costs_only_the_task_that_killed_it():
    # Issue 29, item 10: the tasks queued beside it are tried again, alone; the killer is given
    # up with WorkerDied.
    from active_damping.diagrams.commands.pool import RecyclingProcessPool, WorkerDied

    with RecyclingProcessPool(2) as pool:
        futures = [pool.submit(_dies_on, value) for value in ["a", "die", "b", "c", "d"]]
        outcomes = []
        for future in futures:
            try:
                outcomes.append(future.result(timeout=300))
            except WorkerDied:
                outcomes.append("died")
    assert outcomes == ["a", "died", "b", "c", "d"]


def _run_or_die(document):
    from active_damping.diagrams.commands.sweep import run_document

    if document["controller"]["k3"] == 18.0:
        os.kill(os.getpid(), signal.SIGKILL)
    return run_document(document)


def test_a_sweep_whose_worker_is_killed_leaves_that_run_to_resume(tmp_path, capsys, monkeypatch):
    # Issue 29, item 10: no 'failed' row for a run that never finished, an exit status of 1 and
    # the advice to resume; --resume then runs it.
    import json

    from active_damping.diagrams.commands import sweep as sweep_module

    sweep = write_sweep(tmp_path, "scenario: ideal\noverrides:\n  simulation.duration: 0.5\n"
                                  "grid:\n  controller.k3: [16.0, 18.0, 20.0, 22.0]\n")
    out = tmp_path / "out"
    monkeypatch.setattr(sweep_module, "run_document", _run_or_die)
    assert main(["sweep", str(sweep), "--out", str(out), "--workers", "2", "--quiet"]) == 1
    assert "1 run never finished" in capsys.readouterr().err
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert sorted(row["overrides"]["controller.k3"] for row in rows) == [16.0, 20.0, 22.0]
    assert all(row["status"] == "ok" for row in rows)
    monkeypatch.undo()
    assert main(["sweep", str(sweep), "--out", str(out), "--workers", "2", "--quiet",
                 "--resume"]) == 0
    assert "1 to run" in capsys.readouterr().out
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert sorted(row["overrides"]["controller.k3"] for row in rows) == [16.0, 18.0, 20.0, 22.0]


def test_a_worker_killed_from_outside_costs_no_run(tmp_path):
    # Issue 29, item 10, as found: kill -9 of one worker of a running sweep.
    import json

    sweep = write_sweep(tmp_path, "scenario: ideal\noverrides:\n  simulation.duration: 10.0\n"
                                  "grid:\n  controller.k3: [16.0, 18.0, 20.0, 22.0]\n")
    out = tmp_path / "out"
    process = subprocess.Popen(
        [sys.executable, "-m", "active_damping", "sweep", str(sweep), "--out", str(out),
         "--workers", "2", "--quiet"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True)
    try:
        deadline = time.time() + 120
        workers = []
        while time.time() < deadline and not workers and process.poll() is None:
            time.sleep(0.2)
            workers = [pid for pid in _children(process.pid)
                       if b"spawn_main" in (Path("/proc") / str(pid) / "cmdline").read_bytes()]
        assert workers, "the sweep did not start its workers"
        os.kill(workers[0], signal.SIGKILL)
        _, err = process.communicate(timeout=300)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, err
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert len(rows) == 4 and all(row["status"] == "ok" for row in rows)


def test_an_interrupted_comparison_ends_its_bar_before_it_says_so(tmp_path, capsys, monkeypatch):
    # Issue 29, item 19: "active-damping: interrupted" on a line of its own, not glued to a bar.
    from active_damping.diagrams.running import run as run_module

    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    calls = []
    real = run_module.run_simulation

    def interrupted_on_the_second(scenario, built):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(scenario, built)

    monkeypatch.setattr(run_module, "run_simulation", interrupted_on_the_second)
    assert main(["compare", "paper_synthetic", "--out", str(tmp_path / "c"), "--controllers",
                 "switched,force_regulation", "--set", "simulation.duration=0.3",
                 "--set", "simulation.approach_only=true"]) == 130
    err = capsys.readouterr().err
    assert "1/2 runs" in err
    assert "\nactive-damping: interrupted\n" in err


def test_a_pool_that_fails_fails_its_tasks_instead_of_leaving_them_waiting(monkeypatch):
    # A failure of the pool itself (a submit to a pool shut down meanwhile): every task not
    # finished gets the error, so that no one waits for them forever.
    import concurrent.futures

    from active_damping.diagrams.commands import pool as pool_module

    def refused(self, *arguments, **keywords):
        raise RuntimeError("cannot schedule new futures after shutdown")

    monkeypatch.setattr(concurrent.futures.ProcessPoolExecutor, "submit", refused)
    with pool_module.RecyclingProcessPool(2) as pool:
        futures = [pool.submit(_dies_on, value) for value in "abc"]
        for future in futures:
            with pytest.raises(RuntimeError, match="after shutdown"):
                future.result(timeout=60)
