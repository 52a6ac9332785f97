"""ActuatorParams: the documented defaults (Table 1), overrides, value semantics, validation."""

from __future__ import annotations

import copy
import math
import pickle
import re

import numpy as np
import pytest
from conftest import ALL_KEYWORDS, ISSUE_DEFAULTS, TABLE_DEFAULTS
from hypothesis import given
from hypothesis import strategies as st

import pneuctl
from pneuctl import ActuatorParams, ParameterError, PneuctlError, PneuctlTypeError

# A valid non-default value for every keyword (respecting the cross-field
# rules: p_supply > p_atm, 1 <= polytropic_n <= kappa, area_rod < area_a).
NEW_VALUES = {
    "p_supply": 800e3,
    "p_atm": 95e3,
    "area_a": 800e-6,
    "area_b": 700e-6,
    "area_rod": 20e-6,
    "valve_area_max": 20e-6,
    "discharge_coeff": 0.65,
    "mass": 2.5,
    "damping": 40.0,
    "stroke": 0.2,
    "dead_length": 8e-3,
    "temperature": 310.0,
    "gas_constant": 290.0,
    "kappa": 1.3,
    "polytropic_n": 1.2,
    "stop_stiffness": 3e6,
    "stop_damping": 5e3,
    "coulomb_friction": 7.5,
    "coulomb_velocity": 2e-3,
}

# Fields whose bound is "finite and > 0" (physical, non-zero) vs ">= 0".
POSITIVE = (
    "p_supply",
    "p_atm",
    "area_a",
    "area_b",
    "area_rod",
    "valve_area_max",
    "discharge_coeff",
    "mass",
    "stroke",
    "dead_length",
    "temperature",
    "gas_constant",
    "stop_stiffness",
    "coulomb_velocity",
)
NON_NEGATIVE = ("damping", "stop_damping", "coulomb_friction")


def test_keyword_set_matches_the_documented_api():
    names = [f["name"] for f in ActuatorParams.fields()]
    assert sorted(names) == sorted(ALL_KEYWORDS)
    assert len(set(names)) == len(names)
    assert sorted(ActuatorParams().to_dict()) == sorted(ALL_KEYWORDS)


@pytest.mark.parametrize("name", sorted(TABLE_DEFAULTS))
def test_spec_section_1_default(name):
    assert getattr(ActuatorParams(), name) == pytest.approx(TABLE_DEFAULTS[name], rel=1e-15)


@pytest.mark.parametrize("name", sorted(ISSUE_DEFAULTS))
def test_issue_default(name):
    assert getattr(ActuatorParams(), name) == pytest.approx(ISSUE_DEFAULTS[name], rel=1e-15)


def test_defaults_are_consistent():
    p = ActuatorParams()
    # Table 1: A_r = A_a - A_b.
    assert p.area_rod == pytest.approx(p.area_a - p.area_b, rel=1e-12)
    # Coulomb friction is an option, off by default (the paper has only B v).
    assert p.coulomb_friction == 0.0
    assert p.stop_damping >= 0.0 and p.coulomb_velocity > 0.0


def test_derived_quantities_from_spec_formulas():
    p = ActuatorParams()
    # (9), (14): x_mid = L/2 + l_dead = 55 mm.
    assert p.x_mid_a == pytest.approx(0.10 / 2 + 5e-3, rel=1e-15)
    assert p.x_mid_b == pytest.approx(0.10 / 2 + 5e-3, rel=1e-15)
    # C_r = (2/(k+1))^(k/(k-1)), "0.528" in the documented table.
    assert p.critical_ratio == pytest.approx((2 / 2.4) ** (1.4 / 0.4), rel=1e-14)
    assert abs(p.critical_ratio - 0.528) < 5e-4
    # x_mid > L/2 (a validation rule) holds by construction.
    assert p.x_mid_a > p.stroke / 2 and p.x_mid_b > p.stroke / 2


@given(
    stroke=st.floats(0.01, 1.0),
    dead=st.floats(1e-4, 0.05),
    kappa=st.floats(1.01, 1.7),
)
def test_derived_quantities_follow_overrides(stroke, dead, kappa):
    p = ActuatorParams(stroke=stroke, dead_length=dead, kappa=kappa)
    assert p.x_mid_a == pytest.approx(stroke / 2 + dead, rel=1e-14)
    assert p.x_mid_b == pytest.approx(stroke / 2 + dead, rel=1e-14)
    assert p.critical_ratio == pytest.approx((2 / (kappa + 1)) ** (kappa / (kappa - 1)), rel=1e-12)


def test_fields_declarations():
    p = ActuatorParams()
    for f in ActuatorParams.fields():
        assert set(f) >= {"name", "symbol", "unit", "doc", "default"}
        assert isinstance(f["symbol"], str) and f["symbol"]
        assert isinstance(f["unit"], str) and f["unit"]
        assert isinstance(f["doc"], str) and f["doc"]
        assert f["default"] == getattr(p, f["name"])
        if f["name"] in TABLE_DEFAULTS:
            assert f["default"] == pytest.approx(TABLE_DEFAULTS[f["name"]], rel=1e-15)


@pytest.mark.parametrize("name", ALL_KEYWORDS)
def test_each_keyword_is_overridable_and_readable(name):
    value = NEW_VALUES[name]
    p = ActuatorParams(**{name: value})
    assert getattr(p, name) == value
    assert p.to_dict()[name] == value
    # Every other field keeps its default.
    d0 = ActuatorParams().to_dict()
    for other, v in p.to_dict().items():
        if other != name:
            assert v == d0[other], other
    # replace() gives the same thing, and does not touch the original.
    base = ActuatorParams()
    q = base.replace(**{name: value})
    assert q == p
    assert getattr(base, name) == d0[name]


def test_all_overrides_at_once():
    p = ActuatorParams(**NEW_VALUES)
    for name, value in NEW_VALUES.items():
        assert getattr(p, name) == value
    assert p.x_mid_a == pytest.approx(NEW_VALUES["stroke"] / 2 + NEW_VALUES["dead_length"], rel=1e-15)
    k = NEW_VALUES["kappa"]
    assert p.critical_ratio == pytest.approx((2 / (k + 1)) ** (k / (k - 1)), rel=1e-14)


def test_integer_and_numpy_values_are_accepted():
    assert ActuatorParams(mass=10).mass == 10.0
    assert ActuatorParams(mass=np.float64(3.5)).mass == 3.5
    assert ActuatorParams(mass=np.int64(4)).mass == 4.0


def test_polytropic_n_edges_are_valid():
    assert ActuatorParams(polytropic_n=1.0).polytropic_n == 1.0
    assert ActuatorParams(polytropic_n=1.4).polytropic_n == 1.4  # n = kappa: adiabatic
    assert ActuatorParams(kappa=1.67, polytropic_n=1.6).polytropic_n == 1.6
    for name in NON_NEGATIVE:
        assert getattr(ActuatorParams(**{name: 0.0}), name) == 0.0


def test_immutable():
    p = ActuatorParams()
    with pytest.raises(AttributeError):
        p.mass = 1.0  # type: ignore[misc]
    assert p.mass == TABLE_DEFAULTS["mass"]


# ---------------------------------------------------------------------------
# value semantics
# ---------------------------------------------------------------------------
def test_repr():
    assert repr(ActuatorParams()).startswith("ActuatorParams(")
    p = ActuatorParams(mass=12.0, valve_area_max=1e-5)
    r = repr(p)
    assert r.startswith("ActuatorParams(") and "mass" in r and "valve_area_max" in r
    # The repr rebuilds an equal object.
    assert eval(r, {"ActuatorParams": ActuatorParams}) == p
    assert eval(repr(ActuatorParams()), {"ActuatorParams": ActuatorParams}) == ActuatorParams()


@given(
    mass=st.floats(0.1, 100.0),
    n=st.floats(1.0, 1.4),
    ps=st.floats(2e5, 1e6),
)
def test_repr_roundtrip_property(mass, n, ps):
    p = ActuatorParams(mass=mass, polytropic_n=n, p_supply=ps)
    assert eval(repr(p), {"ActuatorParams": ActuatorParams}) == p


def test_equality_and_hash():
    a, b = ActuatorParams(), ActuatorParams()
    assert a == b and not (a != b)  # noqa: SIM202 (tests __ne__ itself)
    assert hash(a) == hash(b)
    c = ActuatorParams(mass=11.0)
    assert a != c and not (a == c)  # noqa: SIM201 (tests __eq__ itself)
    assert ActuatorParams(mass=11.0) == c and hash(ActuatorParams(mass=11.0)) == hash(c)
    # Usable as dict keys / in sets.
    assert len({a, b, c}) == 2
    assert {a: 1}[b] == 1
    # Comparison with other types is not an error.
    assert a != 1 and a != "x" and a != None  # noqa: E711
    assert not (a == TABLE_DEFAULTS)  # noqa: SIM201 (tests __eq__ with a foreign type)


@pytest.mark.parametrize("name", ALL_KEYWORDS)
def test_every_field_enters_equality(name):
    assert ActuatorParams() != ActuatorParams(**{name: NEW_VALUES[name]})


def test_replace():
    a = ActuatorParams(mass=3.0)
    b = a.replace(damping=20.0)
    assert b.mass == 3.0 and b.damping == 20.0
    assert a.damping == TABLE_DEFAULTS["damping"]  # unchanged
    assert a.replace() == a
    assert a.replace(mass=TABLE_DEFAULTS["mass"]) == ActuatorParams()
    # replace() validates like the constructor.
    with pytest.raises(ParameterError, match="mass"):
        a.replace(mass=-1.0)
    with pytest.raises(ParameterError, match="p_supply"):
        a.replace(p_supply=50e3)
    with pytest.raises(PneuctlError, match="no_such_field"):
        a.replace(no_such_field=1.0)


@pytest.mark.parametrize("p", [ActuatorParams(), ActuatorParams(**NEW_VALUES)], ids=["default", "all-new"])
def test_pickle_and_copy(p):
    for proto in range(2, pickle.HIGHEST_PROTOCOL + 1):
        q = pickle.loads(pickle.dumps(p, protocol=proto))
        assert q == p and hash(q) == hash(p)
        assert isinstance(q, ActuatorParams)
        assert q.to_dict() == p.to_dict()
    assert copy.deepcopy(p) == p
    assert copy.copy(p) == p


def test_to_dict_rebuilds():
    p = ActuatorParams(**NEW_VALUES)
    d = p.to_dict()
    assert isinstance(d, dict)
    assert ActuatorParams(**d) == p
    for name, value in d.items():
        assert getattr(p, name) == value
    d["mass"] = 99.0  # a copy: mutating it does not touch p
    assert p.mass == NEW_VALUES["mass"]


# ---------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------
def _check_param_error(excinfo, name, *bound_words):
    err = excinfo.value
    assert isinstance(err, ParameterError)
    assert isinstance(err, PneuctlError) and isinstance(err, ValueError)
    msg = str(err)
    assert re.search(rf"\b{name}\b", msg), msg
    for w in bound_words:
        assert w in msg, (w, msg)


@pytest.mark.parametrize("name", ALL_KEYWORDS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "-inf"])
def test_non_finite_is_rejected(name, bad):
    with pytest.raises(ParameterError) as ei:
        ActuatorParams(**{name: bad})
    _check_param_error(ei, name, "finite")


# Bounds are stated as ranges: "within [lo, hi]" (lo > 0 for positive
# quantities), "within (lo, hi]", "in (0, 1]".
RANGE_BOUND = re.compile(r"within [\[(]\s*(?P<lo>[-+0-9.e]+)\s*,\s*(?P<hi>[-+0-9.e]+)\s*\]|in \(0, 1\]")
POSITIVE_BOUND = RANGE_BOUND
NON_NEGATIVE_BOUND = re.compile(r"within \[0, ")


@pytest.mark.parametrize("name", POSITIVE)
@pytest.mark.parametrize("bad", [0.0, -1e-9, -5.0])
def test_non_positive_is_rejected(name, bad):
    with pytest.raises(ParameterError) as ei:
        ActuatorParams(**{name: bad})
    _check_param_error(ei, name)
    # the message states the range, whose lower end excludes the value
    m = POSITIVE_BOUND.search(str(ei.value))
    assert m, str(ei.value)
    if m.group("lo") is not None:
        assert float(m.group("lo")) >= 0.0 and (bad < float(m.group("lo")) or bad == 0.0), str(ei.value)


@pytest.mark.parametrize("name", NON_NEGATIVE)
def test_negative_is_rejected(name):
    with pytest.raises(ParameterError) as ei:
        ActuatorParams(**{name: -1.0})
    _check_param_error(ei, name)
    assert NON_NEGATIVE_BOUND.search(str(ei.value)), str(ei.value)


@pytest.mark.parametrize("ps", [101_325.0, 101_324.0, 50e3])
def test_supply_must_exceed_atmosphere(ps):
    with pytest.raises(ParameterError) as ei:
        ActuatorParams(p_supply=ps)
    _check_param_error(ei, "p_supply", "p_atm")
    with pytest.raises(ParameterError) as ei:
        ActuatorParams(p_atm=700e3)  # above the default supply
    msg = str(ei.value)
    assert "p_supply" in msg and "p_atm" in msg


@pytest.mark.parametrize(
    ("overrides", "bad"),
    [
        ({"polytropic_n": 0.99}, 0.99),
        ({"polytropic_n": 0.5}, 0.5),
        ({"polytropic_n": 1.41}, 1.41),
        ({"polytropic_n": 1.3, "kappa": 1.25}, 1.3),
    ],
)
def test_polytropic_n_outside_1_kappa(overrides, bad):
    with pytest.raises(ParameterError) as ei:
        ActuatorParams(**overrides)
    _check_param_error(ei, "polytropic_n", "kappa", "1")


@pytest.mark.parametrize("bad", [1.0, 0.9])
def test_kappa_must_exceed_one(bad):
    with pytest.raises(ParameterError) as ei:
        ActuatorParams(kappa=bad, polytropic_n=1.0)
    _check_param_error(ei, "kappa")


def test_discharge_coefficient_at_most_one():
    with pytest.raises(ParameterError) as ei:
        ActuatorParams(discharge_coeff=1.5)
    _check_param_error(ei, "discharge_coeff", "1")
    assert ActuatorParams(discharge_coeff=1.0).discharge_coeff == 1.0


def test_unknown_keyword_is_rejected_and_named():
    with pytest.raises(PneuctlError) as ei:
        ActuatorParams(supply_pressure=6e5)
    assert isinstance(ei.value, ParameterError)
    assert "supply_pressure" in str(ei.value)


@pytest.mark.parametrize("bad", ["heavy", None, [1.0], {"v": 1.0}, 1 + 2j])
def test_non_number_is_a_type_error(bad):
    with pytest.raises(PneuctlTypeError) as ei:
        ActuatorParams(mass=bad)
    assert isinstance(ei.value, TypeError) and isinstance(ei.value, PneuctlError)
    assert "mass" in str(ei.value)


def test_value_errors_are_catchable_as_value_error():
    caught = []
    for kw in ({"mass": -1.0}, {"p_supply": 1.0}, {"polytropic_n": 2.0}, {"stroke": math.nan}):
        try:
            ActuatorParams(**kw)
        except ValueError as e:  # the documented contract: ParameterError is a ValueError
            caught.append(type(e))
    assert caught == [ParameterError] * 4


def test_exception_hierarchy():
    assert issubclass(pneuctl.PneuctlError, Exception)
    for cls in (pneuctl.ParameterError, pneuctl.InputError, pneuctl.InfeasibleError):
        assert issubclass(cls, pneuctl.PneuctlError) and issubclass(cls, ValueError)
        assert not issubclass(cls, TypeError)
    assert issubclass(pneuctl.PneuctlTypeError, pneuctl.PneuctlError)
    assert issubclass(pneuctl.PneuctlTypeError, TypeError)
    assert not issubclass(pneuctl.PneuctlTypeError, ValueError)
    # The classes are distinct.
    classes = {pneuctl.ParameterError, pneuctl.InputError, pneuctl.InfeasibleError, pneuctl.PneuctlTypeError}
    assert len(classes) == 4


def test_params_compare_for_equality_only_and_help_says_so() -> None:
    import pydoc

    a, b = pneuctl.ActuatorParams(), pneuctl.ActuatorParams(mass=2.0)
    assert a == pneuctl.ActuatorParams() and a != b and hash(a) == hash(pneuctl.ActuatorParams())
    with pytest.raises(TypeError):
        a < b  # noqa: B015
    text = pydoc.render_doc(pneuctl.ActuatorParams)
    for op in ("__lt__", "__le__", "__gt__", "__ge__"):
        assert op not in text


def test_unit_slips_in_mass_and_supply_pressure_are_named():
    # 10430 (grams) was accepted silently; 653 (kPa) was refused without a unit hint.
    with pytest.warns(pneuctl.PneuctlWarning, match=r"mass = 10430 kg .*\[0, 1000\] kg: g given as kg\?"):
        ActuatorParams(mass=10430)
    with pytest.raises(ParameterError, match=r"p_supply = 653 .*> p_atm = 101325 Pa absolute \(kPa given as Pa\?"):
        ActuatorParams(p_supply=653)
    with pytest.raises(ParameterError, match=r"p_supply = 6\.53 .*\(bar given as Pa\?"):
        ActuatorParams(p_supply=6.53)
    # a plausible mass stays silent (pytest turns PneuctlWarning into an error)
    ActuatorParams(mass=500.0)
