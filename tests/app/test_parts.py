"""The app's small parts without a device: equations, the pointer hand,
the map library's refusals, the command line's."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pygard.app import library
from pygard import expr
from pygard.app.hand import PointerHand
from pygard.errors import GardInvalidArgument

GRID = library.Grid(2600, 2200, 0.25)

# expressions built from the allowed grammar; Python itself is the oracle
atoms = st.sampled_from(["x", "y", "pi", "2", "0.5", "(x-325)", "(y-275)"])
exprs = st.recursive(atoms, lambda e: st.one_of(
    st.tuples(e, st.sampled_from(["+", "-", "*"]), e).map(lambda t: f"({t[0]} {t[1]} {t[2]})"),
    st.tuples(st.sampled_from(["sin", "cos", "abs", "sqrt"]), e).map(lambda t: f"{t[0]}({t[1]})"),
    e.map(lambda a: f"-{a}")), max_leaves=8)


@settings(max_examples=150, deadline=None)
@given(text=exprs)
def test_equations_evaluate_like_numpy(text):
    X = np.linspace(0, 650, 7)
    Y = np.linspace(0, 550, 7)
    env = {k: getattr(np, k) for k in ("sin", "cos", "abs", "sqrt", "pi")}
    with np.errstate(all="ignore"):
        want = np.broadcast_to(eval(text, {"__builtins__": {}}, dict(env, x=X, y=Y)), X.shape)  # test oracle only
    got = expr.parse(text, "equation")(X, Y)
    assert np.array_equal(np.isnan(got), np.isnan(want)) and np.allclose(got, want, equal_nan=True)


@pytest.mark.parametrize("text", ["__import__('os').system('true')", "x.__class__", "open('f')", "[x]", "x if y else 1",
                                  "lambda: 1", "'a' * 3", "x[0]", "sin(x, y, x)", "exp(x=1)", "os", "True + x",
                                  "(" * 300, "x" + "+x" * 300, ""])
def test_equations_that_are_not_arithmetic_are_refused(text):
    with pytest.raises(GardInvalidArgument, match="equation"):
        expr.parse(text, "equation")(np.zeros(2), np.zeros(2))


def test_an_equation_that_permits_nothing_is_refused():
    with pytest.raises(GardInvalidArgument, match="permits no cell"):
        library.equation(GRID, "x + 10000", "area")
    m = library.equation(GRID, "(x-325)**2 + (y-275)**2 - 50**2", "area")
    assert m.mrm.permitted_at(325, 275) and not m.mrm.permitted_at(325, 340)


@settings(max_examples=200, deadline=None)
@given(p=st.tuples(st.floats(-500, 1200), st.floats(-500, 1200)), h=st.tuples(st.floats(0, 650), st.floats(0, 550)),
       k=st.floats(0.05, 5), cap=st.floats(1, 60))
def test_the_pointer_hand_is_a_capped_spring_toward_the_pointer(p, h, k, cap):
    hand = PointerHand(k, cap, 0.0)
    assert hand.force(0, *h, 0, 0) == (0.0, 0.0, 0.0)   # released: no force
    hand.move(*p)
    fx, fy, fz = hand.force(0, *h, 0.0, 0.0)
    d = math.dist(p, h)
    assert fz == 0 and math.hypot(fx, fy) <= cap + 1e-9
    assert math.hypot(fx, fy) == pytest.approx(min(k * d, cap), rel=1e-9, abs=1e-9)
    if d > 1e-6:
        assert fx * (p[0] - h[0]) + fy * (p[1] - h[1]) >= 0   # toward the pointer
    hand.release()
    assert hand.force(0, *h, 0, 0)[:2] == (0.0, 0.0)


def test_the_pointer_hand_refuses_bad_values():
    for bad in ((0, 30), (1, 0), (1, 100), (float("nan"), 30)):
        with pytest.raises(GardInvalidArgument):
            PointerHand(*bad)
    with pytest.raises(GardInvalidArgument):
        PointerHand().move(float("inf"), 0)


def test_the_library_refuses_bad_input_with_its_reason():
    with pytest.raises(GardInvalidArgument, match="not a PNG"):
        library.png(GRID, b"not an image")
    with pytest.raises(GardInvalidArgument, match="not a PNG .it is a JPEG image"):
        library.png(GRID, b"\xff\xd8\xff\xe0" + b"\0" * 40)
    with pytest.raises(GardInvalidArgument, match="cannot read as an image"):   # a PNG's signature, then nothing
        library.png(GRID, b"\x89PNG\r\n\x1a\n" + b"\0" * 20)
    with pytest.raises(GardInvalidArgument, match="no data"):
        library.png(GRID, b"")
    with pytest.raises(GardInvalidArgument, match="at least 2"):
        library.trajectory(GRID, [[1, 2]], 4)
    with pytest.raises(GardInvalidArgument, match="finite"):
        library.trajectory(GRID, [[1, 2], [float("nan"), 3]], 4)
    with pytest.raises(GardInvalidArgument, match="band width"):
        library.trajectory(GRID, [[1, 2], [3, 4]], 0)
    with pytest.raises(GardInvalidArgument, match="no bundled map"):
        library.bundled(GRID, "spiral")


def test_the_command_line_refuses_bad_options_in_one_line(capsys, tmp_path):
    from pygard.cli import main

    assert main(["app", "--port", "70000"]) == 2
    assert main(["app", "--speed", "0"]) == 2
    assert main(["app", "--token", "short"]) == 2
    assert main(["app", "--patient", "Jane Doe"]) == 2     # a store id, never a name
    assert main(["app", "--db", "mysql://host/db"]) == 2
    assert main(["app", "--data", str(tmp_path), "--patient", "P-00000000"]) == 2   # not in that store
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 6 and all(line.startswith("gard: error: ") for line in err)
    assert "is not a patient id" in err[3] and "not supported" in err[4]
    assert "no patient P-00000000 in the store" in err[5]
