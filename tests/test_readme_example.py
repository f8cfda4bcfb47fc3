"""The README's "build your own diagram" example runs and damps the oscillation."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_example_runs_and_damps():
    (code,) = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    namespace = {}
    exec(compile(code, "README.md", "exec"), namespace)
    environment = namespace["environment"]
    context = namespace["context"]
    z = environment.get_state_output_port().Eval(environment.GetMyContextFromRoot(context))
    assert abs(z[0]) < 1e-3   # from 20 mm
    controller = namespace["controller"]
    tool = namespace["tool"]
    z3 = tool.get_state_output_port().Eval(tool.GetMyContextFromRoot(context))
    assert controller.lyapunov([*z, *z3]) < 1e-3 * controller.lyapunov([0.02, 0.0, -0.05, 0.0])
