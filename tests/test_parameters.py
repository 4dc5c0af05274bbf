"""Parameter sets: conversions both ways and a clear error for every invalid value."""

import math

import numpy as np
import pytest

from viscostring.core.basis import SineBasis
from viscostring.core.excitation import Constant, Harmonic, Held
from viscostring.core.materials import HereditaryKernel, Prony, ThreeParameter, make_material
from viscostring.core.model import StringModel
from viscostring.core.parameters import (NondimensionalParameters, PhysicalParameters, fig4_physical)

GOOD = dict(L=1.0, rho=7860.0, A=1.3333333333333333e-06, E1=3e10, E2=3e10, eta2=614231.226819347, T0=100.0)


def test_fig4_physical_set_gives_the_paper_nondimensional_values():
    nd = fig4_physical().to_nondimensional()
    assert nd.k1 == pytest.approx(20.0, rel=1e-12), nd
    assert nd.k2 == pytest.approx(0.5, rel=1e-12), nd
    assert nd.k3 == pytest.approx(1000.0, rel=1e-12), nd


def test_round_trip_nondimensional_physical():
    nd = NondimensionalParameters(k1=7.5, k2=0.3, k3=42.0)
    p = PhysicalParameters.from_nondimensional(nd, L=0.3, rho=1200.0, A=1e-4, T0=400.0)
    back = p.to_nondimensional()
    for name in ("k1", "k2", "k3"):
        assert getattr(back, name) == pytest.approx(getattr(nd, name), rel=1e-12), name
    # scales of docs/model.md section 1
    c2 = math.sqrt(400.0 / (1200.0 * 1e-4))
    assert p.wave_speed == pytest.approx(c2, rel=1e-14)
    assert p.time_scale == pytest.approx(0.3 / c2, rel=1e-14)
    assert p.speed_to_c(c2 / 2) == pytest.approx(0.5, rel=1e-14)
    assert p.acceleration_to_dc(10.0) == pytest.approx(10.0 * 0.3 / c2 ** 2, rel=1e-14)
    assert p.tau(p.t(1.7)) == pytest.approx(1.7, rel=1e-14)


def test_fluid_material_E2_zero_has_k2_one():
    p = PhysicalParameters(**{**GOOD, "E2": 0.0})
    assert p.to_nondimensional().k2 == 1.0


@pytest.mark.parametrize("name", ["L", "rho", "A", "T0", "E1", "eta2"])
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_positive_physical_parameters_are_checked(name, bad):
    with pytest.raises(ValueError) as err:
        PhysicalParameters(**{**GOOD, name: bad})
    msg = str(err.value)
    assert name in msg and repr(bad) in msg, msg


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("-inf")])
def test_E2_must_be_nonnegative(bad):
    with pytest.raises(ValueError, match=r"E2 must"):
        PhysicalParameters(**{**GOOD, "E2": bad})


@pytest.mark.parametrize("bad", ["1.0", None, True])
def test_non_numbers_are_rejected(bad):
    with pytest.raises(ValueError, match="L must be a finite real number"):
        PhysicalParameters(**{**GOOD, "L": bad})


@pytest.mark.parametrize("kw, pattern", [
    (dict(k1=-1.0), r"k1 must be >= 0"),
    (dict(k2=0.0), r"k2 must lie in \(0, 1\]"),
    (dict(k2=1.5), r"k2 must lie in \(0, 1\]"),
    (dict(k3=0.0), r"k3 must be > 0"),
    (dict(k3=float("nan")), r"k3 must be a finite"),
])
def test_nondimensional_parameters_are_checked(kw, pattern):
    args = {**dict(k1=20.0, k2=0.5, k3=1000.0), **kw}
    with pytest.raises(ValueError, match=pattern):
        NondimensionalParameters(**args)


@pytest.mark.parametrize("bad", [0, -3, 2.5, "4", 10 ** 6])
def test_mode_count_must_be_integer_at_least_one(bad):
    with pytest.raises(ValueError, match=r"n_modes must be an integer in \[1, "):
        SineBasis(bad)


def test_other_invalid_inputs_name_their_argument():
    mat = make_material("elastic", NondimensionalParameters(20.0))
    with pytest.raises(ValueError, match="strain must be one of"):
        StringModel(4, mat, strain="global")
    with pytest.raises(ValueError, match="material kind must be one of"):
        make_material("plastic", NondimensionalParameters(20.0))
    with pytest.raises(ValueError, match=r"tension must be > 0"):
        Constant(0.2, tension=0.0)
    with pytest.raises(ValueError, match=r"nu must lie in \(-1, 1\)"):
        Harmonic(nu=1.0, Omega_f=2.0)
    with pytest.raises(ValueError, match="c must be a finite"):
        Held().set(float("nan"), 0.0, 1.0, 0.0)
    with pytest.raises(ValueError, match=r"g\[0\] must be > 0"):
        Prony(20.0, [0.0], [1.0])
    with pytest.raises(ValueError, match=r"sum\(g\) must be <= 1"):
        Prony(20.0, [0.6, 0.6], [1.0, 2.0])
    with pytest.raises(ValueError, match="scheme must be one of"):
        ThreeParameter(20.0, 0.5, 10.0, scheme="euler")
    with pytest.raises(ValueError, match=r"relaxation phi\(0\) must be 1"):
        HereditaryKernel(20.0, lambda t: 2.0 + 0 * np.asarray(t))
    with pytest.raises(ValueError, match="relaxation table times must start at 0"):
        HereditaryKernel(20.0, ([0.5, 1.0], [1.0, 0.5]))
