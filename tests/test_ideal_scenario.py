import json

import numpy as np
import pytest

from active_damping.diagrams.commands.cli import main
from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.schema import load_scenario


@pytest.mark.slow
def test_ideal_scenario_damps_the_oscillation():
    damped = simulate(load_scenario("ideal"))
    undamped = simulate(load_scenario("ideal", {"controller.type": "hover"}))
    d, u = damped.metrics(), undamped.metrics()
    print(f"ideal: settling {d['settling_time']} s, peak force {d['peak_force']:.2f} N, "
          f"residual {1e3 * d['residual_amplitude']:.3f} mm p-p "
          f"(undamped {1e3 * u['residual_amplitude']:.2f} mm)")
    assert u["first_contact_time"] is None
    assert u["residual_amplitude"] > 0.02
    assert d["residual_amplitude"] < 0.1 * u["residual_amplitude"]
    assert d["settling_time"] is not None and d["settling_time"] < 1.5
    assert d["peak_force"] <= 35.0
    values = damped.extra["lyapunov"]
    assert np.max(values - np.minimum.accumulate(values)) <= 1e-6 * values[0]


def test_cli_writes_every_output(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["run", "ideal", "--out", str(out), "--quiet", "--set", "simulation.duration=0.3"])
    assert code == 0
    for name in ("positions.png", "force.png", "lyapunov.png", "metrics.json", "log.csv",
                 "log.npz", "diagram.dot"):
        assert (out / name).stat().st_size > 0, name
    report = json.loads((out / "metrics.json").read_text())
    assert report["scenario"] == "ideal"
    log = np.load(out / "log.npz")
    assert log["time"][-1] == pytest.approx(0.3)
    assert "peak_force" in capsys.readouterr().out
    # No temporary files left behind: only the manifest of the files the run wrote.
    assert [p.name for p in out.glob(".*")] == [".active-damping-run.json"]


@pytest.mark.parametrize("argv, message", [
    (["run", "ideal", "--set", "environment.masses=[-1]"], "environment.masses[0]: must be positive"),
    (["run", "ideal", "--set", "nonsense"], "expected KEY=VALUE"),
    (["run", "no_such_scenario"], "no scenario named"),
    (["run", "ideal", "--set", "controller.p4=1"], "controller.p4"),
    (["fly"], "invalid choice"),
])
def test_cli_bad_input_exits_2_with_one_line(argv, message, capsys):
    with pytest.raises(SystemExit) if argv == ["fly"] else _no_exception() as info:
        code = main(argv)
    code = info.value.code if argv == ["fly"] else code
    assert code == 2
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1 and "Traceback" not in err


class _no_exception:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_cli_rerun_into_the_same_folder_keeps_one_run(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "ideal", "--out", str(out), "--quiet", "--set", "simulation.duration=0.2"]) == 0
    assert (out / "lyapunov.png").exists()
    # A scenario without the full-state law writes no V3 figure: the old one must not linger.
    assert main(["run", "ideal", "--out", str(out), "--quiet", "--set", "simulation.duration=0.2",
                 "--set", "controller.type=hover"]) == 0
    assert not (out / "lyapunov.png").exists()
    assert (out / "positions.png").exists() and (out / "log.csv").exists()
    assert json.loads((out / "metrics.json").read_text())["first_contact_time"] is None
