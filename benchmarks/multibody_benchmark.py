"""The method on Drake's multibody plant, against the lumped plant of its own equations.

    python benchmarks/multibody_benchmark.py [--part agreement | off_model] [--seeds 0 1 2]
                                             [--rendered]
    python benchmarks/multibody_benchmark.py --press

Without ``--press`` it runs, and prints as one table:
- where the two plants should agree (on axis, frictionless, point contact of the paper's
  stiffness, no dissipation): the full-state law of ``ideal`` and the switched law with the true
  state, each on both plants, with the largest difference of z1 and of the contact force over
  the run; the same with the paper's arm (on its own plant with the law at its tip, and as bodies
  of the multibody plant); then ``paper_drake_synthetic`` against ``paper_improved_synthetic`` on
  the ideal tool and ``paper_drake_arm_synthetic`` against ``paper_improved_synthetic`` (the arm),
  the observer in the loop, seed by seed;
- off the model, seed by seed: ``paper_drake_offset``, ``paper_drake_hydro``,
  ``paper_drake`` on a mount tilted 15 deg from the normal and ``paper_drake_arm`` pressed as
  ``paper_drake_offset`` is (synthetic; rendered too with ``--rendered``): the criteria's figures, whether they pass, the supervisor's trips and causes.

With ``--press`` it presses the tool's tip into the box (its state set, the box at rest) over a
range of penetrations at several speeds, in and out, for Drake's point and hydroelastic contact,
and fits the force against the penetration with the project's contact laws (linear K; Hertz
c delta^e): the ``model.contact`` a user would identify on a real cell.
"""

import argparse
import sys

import numpy as np

from active_damping import load_scenario, simulate

# The lumped plant with the paper's true contact (linear, 10000 N/m); the multibody plant with
# Drake's point contact of that stiffness.
LUMPED = {"contact.type": "linear", "contact.stiffness": 10000.0}
MULTIBODY = {"environment.type": "multibody", "contact.type": "drake",
             "contact.point_stiffness": 10000.0}
TILTED = {"environment.mount_axis": [float(np.sin(np.radians(15.0))), 0.0,
                                     -float(np.cos(np.radians(15.0)))]}
# paper_drake_offset's departures from paper_drake, for the arm.
OFFSET = {"environment.contact_offset": [0.03, 0.0, 0.0], "environment.tilt_stiffness": 200.0,
          "environment.tilt_damping": 2.0, "contact.static_friction": 0.5,
          "contact.dynamic_friction": 0.5}


def _figures(result):
    metrics = result.metrics()
    criteria = metrics["criteria"]
    trips = metrics.get("supervisor_trips") or []
    return {"peak": criteria["peak_force"]["value"],
            "residual": criteria["residual_amplitude"]["value"],
            "stationary": criteria["stationary_force_error"]["value"],
            "rms": criteria["estimation_rms"]["value"],
            "passed": metrics["passed"], "diverged": metrics.get("diverged"),
            "trips": ", ".join(f"{trip['cause']} at {trip['time']:.2f} s" for trip in trips),
            "account": metrics.get("energy_account_error")}


def _difference(one, other):
    n = min(one.time.size, other.time.size)
    return (float(np.max(np.abs(one.z1[:n] - other.z1[:n]))),
            float(np.max(np.abs(one.contact_force[:n] - other.contact_force[:n]))))


def agreement_rows(seeds):
    rows = []
    cases = [("ideal", "full-state law, true state", {}, {}),
             ("paper_synthetic", "switched law, true state",
              {"tool.type": "ideal", "sensing.estimate": "truth"},
              {"tool.type": "ideal", "sensing.estimate": "truth"}),
             ("paper_synthetic", "the arm, switched law, true state",
              {"sensing.estimate": "truth"}, {"sensing.estimate": "truth"})]
    for name, what, one, other in cases:
        lumped = simulate(load_scenario(name, {**LUMPED, **one}))
        drake = simulate(load_scenario(name, {**MULTIBODY, **other}))
        dz, df = _difference(lumped, drake)
        rows.append((what, "-", _figures(lumped), _figures(drake), dz, df))
    for seed in seeds:
        lumped = simulate(load_scenario("paper_improved_synthetic",
                                        {"tool.type": "ideal", "seed": seed}))
        drake = simulate(load_scenario("paper_drake_synthetic", {"seed": seed}))
        dz, df = _difference(lumped, drake)
        rows.append(("paper_improved's observer", seed, _figures(lumped), _figures(drake), dz, df))
    for seed in seeds:
        lumped = simulate(load_scenario("paper_improved_synthetic", {"seed": seed}))
        drake = simulate(load_scenario("paper_drake_arm_synthetic", {"seed": seed}))
        dz, df = _difference(lumped, drake)
        rows.append(("paper_improved's observer, the arm", seed, _figures(lumped),
                     _figures(drake), dz, df))
    return rows


def off_model_rows(seeds, rendered):
    cases = [("paper_drake_offset_synthetic", {}), ("paper_drake_hydro_synthetic", {}),
             ("paper_drake_synthetic", TILTED), ("paper_drake_arm_synthetic", OFFSET)]
    if rendered:
        cases += [("paper_drake", {}), ("paper_drake_offset", {}), ("paper_drake_hydro", {}),
                  ("paper_drake", TILTED), ("paper_drake_arm", {})]
    rows = []
    for name, overrides in cases:
        label = name + {id(TILTED): " (mount 15 deg off)", id(OFFSET): " (offset, tilting, "
                        "friction)"}.get(id(overrides), "")
        for seed in seeds:
            rows.append((label, seed, _figures(simulate(load_scenario(
                name, {**overrides, "seed": seed})))))
    return rows


def _mm(value):
    return "-" if value is None else f"{1e3 * value:.3f}"


def print_agreement(agreement):
    print("| case | seed | peak N (lumped / multibody) | max dz1 mm | max df N | "
          "estimate RMS mm (lumped / multibody) | passed |")
    print("|---|---|---|---|---|---|---|")
    for what, seed, one, other, dz, df in agreement:
        print(f"| {what} | {seed} | {one['peak']:.2f} / {other['peak']:.2f} | {1e3 * dz:.4f} | "
              f"{df:.3f} | {_mm(one['rms'])} / {_mm(other['rms'])} | "
              f"{one['passed']} / {other['passed']} |")


def print_off_model(off_model):
    print("| case | seed | peak N | residual mm | stationary error N | estimate RMS mm | "
          "passed | trips | diverged | energy account error |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for label, seed, f in off_model:
        account = "-" if f["account"] is None else f"{100 * f['account']:.2f} %"
        print(f"| {label} | {seed} | {f['peak']:.2f} | {_mm(f['residual'])} | "
              f"{f['stationary']:+.3f} | {_mm(f['rms'])} | {f['passed']} | {f['trips'] or '-'} | "
              f"{f['diverged']} | {account} |")


def press(speeds=(0.0, 0.01, 0.05), depths=np.linspace(0.0001, 0.003, 30)):
    """(model, speed, direction, fitted linear K, fitted Hertz c and e, their RMS residuals)
    per pressing case."""
    from pydrake.systems.framework import DiagramBuilder
    from active_damping.systems.plant.multibody import ContactMaterial, add_workpiece_plant
    rows = []
    for model, material in (("point", ContactMaterial(point_stiffness=10000.0, dissipation=0.0)),
                            ("point, dissipation 2 s/m",
                             ContactMaterial(point_stiffness=10000.0, dissipation=2.0)),
                            ("hydroelastic 2 MPa", ContactMaterial(model="hydroelastic",
                                                                   hydroelastic_modulus=2.0e6))):
        builder = DiagramBuilder()
        workpiece = add_workpiece_plant(
            builder, [10.0], [2000.0], [3.0], [1.0, 0.0, 0.2], 0.4, [0.0, 0.0, -1.0],
            contact_model="point" if material.model == "point" else "hydroelastic_with_fallback")
        workpiece.add_tool_body(material)
        ports = workpiece.finalize(builder)
        diagram = builder.Build()
        context = diagram.CreateDefaultContext()
        for name in ("tool_acceleration", "measured_force"):
            port = ports.inputs[name][0]
            port.FixValue(diagram.GetSubsystemContext(port.get_system(), context), [0.0])
        force_port = ports.outputs["contact_force"]
        force_context = diagram.GetSubsystemContext(force_port.get_system(), context)
        for speed in speeds:
            for direction, sign in (("press", 1.0), ("release", -1.0)):
                if speed == 0.0 and sign < 0:
                    continue
                forces = []
                for depth in depths:
                    workpiece.set_tool_state(context, float(depth), sign * speed)
                    forces.append(force_port.Eval(force_context)[0])
                forces = np.asarray(forces)
                K = float(depths @ forces / (depths @ depths))
                linear_rms = float(np.sqrt(np.mean((forces - K * depths) ** 2)))
                exponent, log_c = np.polyfit(np.log(depths), np.log(forces), 1)
                hertz = np.exp(log_c) * depths ** exponent
                hertz_rms = float(np.sqrt(np.mean((forces - hertz) ** 2)))
                rows.append((model, speed, direction if speed else "-", K, linear_rms,
                             float(np.exp(log_c)), float(exponent), hertz_rms,
                             float(forces[np.argmin(np.abs(depths - 0.0015))])))
    print("| Drake's contact | speed m/s | | linear K N/m (RMS N) | Hertz c, e (RMS N) | "
          "force at 1.5 mm N |")
    print("|---|---|---|---|---|---|")
    for model, speed, direction, K, linear_rms, c, e, hertz_rms, at in rows:
        print(f"| {model} | {speed:g} | {direction} | {K:.0f} ({linear_rms:.2f}) | "
              f"{c:.3g}, {e:.2f} ({hertz_rms:.2f}) | {at:.2f} |")
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--rendered", action="store_true", help="the rendered runs too")
    parser.add_argument("--press", action="store_true", help="the press test alone")
    parser.add_argument("--part", choices=("agreement", "off_model"), default=None,
                        help="one of the two tables (default: both)")
    args = parser.parse_args(argv)
    if args.press:
        press()
        return 0
    if args.part in (None, "agreement"):
        print_agreement(agreement_rows(args.seeds))
    if args.part is None:
        print()
    if args.part in (None, "off_model"):
        print_off_model(off_model_rows(args.seeds, args.rendered))
    return 0


if __name__ == "__main__":
    sys.exit(main())
