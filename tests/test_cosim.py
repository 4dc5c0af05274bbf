"""Co-simulation master on a minimal pair with a known answer, failure reporting, and SSP files.

The pair: two instances of one integrator FMU, y' = gain * u with u held over the step (exact),
wired as an oscillator x' = v, v' = -w^2 x. With zero-order hold the master's schemes are exactly
known maps: Gauss-Seidel (x first) is the symplectic Euler map, Jacobi the explicit Euler map;
both converge to x = cos(w t) + (v0/w) sin(w t) at first order.
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd

from viscostring.cosim import (ComponentSpec, ConnectionSpec, CosimError, SystemSpec, read_ssp,
                               simulate, write_ssp)

OMEGA = 2.0
X0, V0 = 1.0, 0.5          # v0 != 0: a missing initial exchange would feed u = 0 into step 1
SLAVE = textwrap.dedent('''
    """Test FMU: y' = gain * u, u held over the step (exact update), y(t0) = y0; the step that
    would pass fail_time is refused (Discard) with a log message, and so is every later one."""
    from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
    from pythonfmu.enums import Fmi2Status


    class CosimTestIntegrator(Fmi2Slave):
        description = "Integrator y' = gain * u (master test component)"

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.gain, self.y0, self.fail_time, self.u = 1.0, 0.0, 1.0e300, 0.0
            self.y, self._t, self._t0, self._failed = 0.0, None, 0.0, False
            for name in ("gain", "y0", "fail_time"):
                self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                            variability=Fmi2Variability.fixed))
            self.register_variable(Real("u", causality=Fmi2Causality.input))
            self.register_variable(Real("y", causality=Fmi2Causality.output,
                                        getter=lambda: self.y0 if self._t is None else self.y))

        def setup_experiment(self, start_time, stop_time, tolerance):
            self._t0 = start_time

        def exit_initialization_mode(self):
            self._t, self.y = self._t0, self.y0

        def do_step(self, current_time, step_size):
            if self._failed:
                self.log(f"step at t={current_time!r} refused: failed before", Fmi2Status.error)
                return False
            if abs(current_time - self._t) > 1e-9 * max(1.0, abs(self._t)):
                self.log(f"communication point {current_time!r} != FMU time {self._t!r}", Fmi2Status.error)
                self._failed = True
                return False
            if current_time + step_size > self.fail_time * (1 + 1e-12):
                self.log(f"planned failure at t={current_time!r}", Fmi2Status.error)
                self._failed = True
                return False
            self.y += self.gain * self.u * step_size
            self._t = current_time + step_size
            return True
''')


@pytest.fixture(scope="module")
def pair_fmu(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pair")
    script = folder / "cosimtest_integrator_slave.py"   # unique: pythonfmu caches slaves by name
    script.write_text(SLAVE)
    proc = subprocess.run([sys.executable, "-c", "import sys; from pythonfmu import FmuBuilder; "
                           "FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2])", str(script),
                           str(folder)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"building the pair FMU failed:\n{proc.stderr}"
    return folder / "CosimTestIntegrator.fmu"


def oscillator(fmu, **extra) -> SystemSpec:
    comps = [ComponentSpec("x", str(fmu), {"gain": 1.0, "y0": X0}),
             ComponentSpec("v", str(fmu), {"gain": -OMEGA ** 2, "y0": V0})]
    for key, value in extra.items():
        comp, var = key.split("__")
        next(c for c in comps if c.name == comp).parameters[var] = value
    cons = [ConnectionSpec(("v", "y"), ("x", "u")), ConnectionSpec(("x", "y"), ("v", "u"))]
    return SystemSpec("oscillator", comps, cons)


def reference_map(scheme: str, h: float, n: int) -> np.ndarray:
    x, v = X0, V0
    out = [x]
    for _ in range(n):
        x_new = x + h * v
        v = v - OMEGA ** 2 * h * (x_new if scheme == "gauss-seidel" else x)
        x = x_new
        out.append(x)
    return np.array(out)


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_schemes_are_the_known_discrete_maps(pair_fmu, scheme):
    h, n = 0.01, 100
    res = simulate(oscillator(pair_fmu), stop_time=n * h, step=h, record=["x.y", "v.y"], scheme=scheme)
    ref = reference_map(scheme, h, n)
    err = np.max(np.abs(res["x.y"] - ref))
    assert err < 1e-13, f"{scheme}: master differs from its zero-order-hold map by {err:.2e}"
    assert res.time[-1] == pytest.approx(1.0, abs=1e-15) and len(res.time) == n + 1


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_first_order_convergence_to_the_analytic_oscillator(pair_fmu, scheme):
    T = 1.0
    exact = math.cos(OMEGA * T) + V0 / OMEGA * math.sin(OMEGA * T)
    errors = []
    for h in (0.01, 0.005, 0.0025):
        res = simulate(oscillator(pair_fmu), stop_time=T, step=h, record=["x.y"], scheme=scheme)
        errors.append(abs(res["x.y"][-1] - exact))
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert all(0.9 < p < 1.1 for p in orders), f"{scheme}: observed orders {orders}, expected 1"


def test_failure_names_component_function_and_time(pair_fmu):
    spec = oscillator(pair_fmu, v__fail_time=0.5)
    with pytest.raises(CosimError) as info:
        simulate(spec, stop_time=1.0, step=0.01, record=["x.y"])
    err = info.value
    assert err.component == "v", f"failing component {err.component!r}, expected 'v'"
    assert err.function == "fmi2DoStep" and err.status == "discard", f"{err.function} {err.status}"
    assert err.time == pytest.approx(0.5, abs=1e-9), f"failure time {err.time}, expected 0.5 s"
    assert "planned failure" in str(err) and "'v'" in str(err), f"message: {err}"


def test_bad_system_descriptions_are_refused(pair_fmu):
    spec = oscillator(pair_fmu)
    spec.connections.append(ConnectionSpec(("x", "y"), ("x", "u")))
    with pytest.raises(ValueError, match="already connected"):
        simulate(spec, stop_time=0.1, step=0.01)
    spec = oscillator(pair_fmu)
    spec.connections[0] = ConnectionSpec(("w", "y"), ("x", "u"))
    with pytest.raises(ValueError, match="unknown component 'w'"):
        simulate(spec, stop_time=0.1, step=0.01)
    spec = oscillator(pair_fmu)
    spec.connections[0] = ConnectionSpec(("v", "z"), ("x", "u"))
    with pytest.raises(ValueError, match="no variable 'z'"):
        simulate(spec, stop_time=0.1, step=0.01)
    with pytest.raises(ValueError, match="whole number of communication steps"):
        simulate(oscillator(pair_fmu), stop_time=0.105, step=0.01)


def test_ssp_round_trip_and_fmpy_reader(pair_fmu, tmp_path):
    spec = oscillator(pair_fmu)
    source = "resources/CosimTestIntegrator.fmu"
    for c in spec.components:
        c.source = source
    spec.step, spec.stop_time = 0.01, 1.0
    path = write_ssp(spec, tmp_path / "pair.ssp", {source: pair_fmu})
    ssd = read_ssd(str(path), validate=True)        # fmpy's reader, with schema validation
    assert [c.name for c in ssd.system.elements] == ["x", "v"], "fmpy sees both components"
    assert len(ssd.system.connections) == 2
    back = read_ssp(path)
    assert [(c.name, c.source, c.parameters) for c in back.components] == \
        [(c.name, c.source, c.parameters) for c in spec.components], "components differ after reading"
    assert back.connections == spec.connections and back.step == 0.01 and back.stop_time == 1.0
    res = simulate(path, record=["x.y"])               # default experiment from the file
    ref = reference_map("gauss-seidel", 0.01, 100)
    assert np.max(np.abs(res["x.y"] - ref)) < 1e-13, "the SSP runs like the spec it came from"


def test_belt_ssp_is_standard_and_complete(belt_ssp):
    ssd = read_ssd(str(belt_ssp), validate=True)
    names = [c.name for c in ssd.system.elements]
    assert names == ["tight", "slack", "drive"], f"components {names}"
    assert len(ssd.system.connections) == 8, "3 inputs per span + 2 feedback connections"
    for comp in ssd.system.elements:
        values = comp.parameterBindings[0].parameterValues[0].parameters
        assert values, f"{comp.name} has no parameter values"
    spec = read_ssp(belt_ssp)
    assert spec.component("tight").parameters["L"] == 0.30 and spec.component("slack").parameters["L"] == 0.25
    assert spec.component("tight").parameters["T0"] == pytest.approx(527.2, abs=0.1), \
        "span reference tension = the drive's mean tight-span tension"
    assert spec.step == 2e-4 and spec.scheme == "gauss-seidel"


@pytest.mark.slow
def test_readme_belt_example_runs(belt_ssp):
    import re
    from pathlib import Path
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    blocks = [b for b in re.findall(r"```python\n(.*?)```", text, re.S) if "belt_drive.ssp" in b]
    assert len(blocks) == 1, "the README should hold one Python example of the belt system"
    namespace = {}
    exec(compile(blocks[0].replace("models/belt_drive.ssp", str(belt_ssp)), "README.md", "exec"), namespace)
    res = namespace["res"]
    assert res["tight.f[1]"].shape == (501,), f"0.1 s / 2e-4 s + 1 samples, got {res['tight.f[1]'].shape}"
    assert 500.0 < res["drive.tight_tension"].mean() < 550.0, "tight span tension ~527 N"


def test_master_step_by_step_advances_time_and_matches_run(pair_fmu):
    """Master.step advances the master's time: repeated calls continue the run (the FMU refuses
    a repeated communication point) and give the same numbers as run()."""
    from viscostring.cosim import Master
    h, n = 0.01, 20
    with Master(oscillator(pair_fmu)) as master:
        master.record(["x.y"])
        master.initialize()
        xs = [master.values["x.y"]]
        for k in range(n):
            master.step(h)
            assert master.time == pytest.approx((k + 1) * h, abs=1e-15), f"time after step {k + 1}: {master.time}"
            xs.append(master.values["x.y"])
    ref = reference_map("gauss-seidel", h, n)
    assert np.max(np.abs(np.array(xs) - ref)) < 1e-13, "step-by-step run differs from the known map"
