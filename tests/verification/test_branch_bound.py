"""The branch and bound's stops: the deadline and the budget are checked between pieces of
work (the starting boxes too), and the bound returned when it stops early still holds.

The functions have closed-form sups (sin·cos: 1; a shifted parabola: 0), the trig q-box
hook ``everywhere`` is checked on an array whose sup is the sum of its coefficients.
"""

from __future__ import annotations

import math
import time
import types

import casadi as ca
import numpy as np
import pytest

from vatc.model import ArmDescription, Link, ManipulatorModel
from vatc.verification import branch_bound as bb
from vatc.verification.constants import trig_tensors
from vatc.verification.trig_polynomial import TrigArray
from vatc.verification.trig_tensor import TrigTensor, _Enclosure, certify_tensor

GRID = 8  # starting boxes per axis of the sin·cos search: 64 in all


def _sin_cos() -> bb.Objective:
    x = ca.SX.sym("x", 2)
    lo, hi = np.full(2, -math.pi), np.full(2, math.pi)
    return bb.Objective(
        "toy", x, ca.sin(x[0]) * ca.cos(x[1]), ca.SX.sym("p", 0), np.zeros(0), lo, hi
    )


def _grid_boxes(obj: bb.Objective) -> types.SimpleNamespace:
    """GRID² starting boxes tiling the objective's box (one column each)."""
    edges = np.linspace(-math.pi, math.pi, GRID + 1)
    i, j = np.indices((GRID, GRID)).reshape(2, -1)
    lower = np.stack([edges[i], edges[j]])
    upper = np.stack([edges[i + 1], edges[j + 1]])
    return types.SimpleNamespace(name="toy", lower=lower, upper=upper, active=obj.active)


class _Hooked:
    """The objective's enclosure with an ``everywhere`` bound (|sin·cos| ≤ 1) and a count
    of the columns it was given per call."""

    def __init__(self, obj: bb.Objective, bound: float | None = 1.0) -> None:
        self.obj, self.calls = obj, []
        if bound is not None:
            self.everywhere = lambda: bound

    def __call__(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, ...]:
        self.calls.append(lo.shape[1])
        return self.obj.enclose(lo, hi)


def test_pieces_give_the_bounds_of_one_call():
    """A far deadline only splits the calls (first piece small): same boxes, same bounds."""
    obj = _sin_cos()
    one = bb.search(_Hooked(obj), _grid_boxes(obj), rtol=1e-6, batch=64)
    hooked = _Hooked(obj)
    split = bb.search(
        hooked, _grid_boxes(obj), rtol=1e-6, batch=64, deadline=time.monotonic() + 1e6
    )
    assert hooked.calls[0] == bb.FIRST_PIECE < GRID * GRID  # the starting boxes in pieces
    assert (split.upper, split.target, split.boxes, split.converged) == (
        one.upper,
        one.target,
        one.boxes,
        one.converged,
    )
    assert one.converged and one.target <= 1.0 <= one.upper <= 1.0 + 1e-5


@pytest.mark.parametrize("stop", ["deadline", "budget"])
def test_a_search_stopped_among_its_starting_boxes_keeps_a_valid_bound(stop):
    obj = _sin_cos()
    hooked = _Hooked(obj, bound=1.25)
    options = {"deadline": time.monotonic() - 1.0} if stop == "deadline" else {"budget": 5}
    res = bb.search(hooked, _grid_boxes(obj), rtol=1e-6, batch=4, **options)
    assert sum(hooked.calls) == res.boxes < GRID * GRID  # some starting boxes never evaluated
    assert not res.converged
    assert res.upper == 1.25  # those boxes: the hook's bound (≥ the sup 1)
    assert -1.0 <= res.target <= 1.0 and res.proven <= res.target


def test_without_the_hook_an_unevaluated_box_is_unbounded():
    obj = _sin_cos()
    res = bb.search(_Hooked(obj, bound=None), _grid_boxes(obj), rtol=1e-6, budget=1, batch=4)
    assert res.upper == math.inf and not res.converged


def test_a_search_stopped_inside_a_sweep_keeps_the_parents():
    """Budget reached between two pieces of one sweep's children: the parents not split
    keep their bound, which still holds (sup of −(x − 0.3)² over [−1, 1] is 0)."""
    x = ca.SX.sym("x", 1)
    obj = bb.Objective(
        "parabola", x, -((x[0] - 0.3) ** 2), ca.SX.sym("p", 0), np.zeros(0), -np.ones(1), np.ones(1)
    )
    full = bb.maximize(obj, rtol=1e-12, atol=1e-14, batch=8)
    # 1 + 2 + 4 + 8 boxes, then the fourth sweep's 16 children: the budget's 3 left end it
    # after two parents (4 children, the least whole number of pairs reaching it)
    cut = bb.maximize(obj, rtol=1e-12, atol=1e-14, batch=8, budget=18)
    assert full.converged and not cut.converged
    assert cut.boxes == 19 < full.boxes
    assert 0.0 <= full.upper <= cut.upper and cut.attained <= 0.0


def _relative_arm() -> ManipulatorModel:
    links = (Link.uniform_rod(3.0, 0.5), Link.uniform_rod(2.0, 0.4), Link(0.7, 0.4, 0.3, 0.01))
    return ManipulatorModel(ArmDescription(links=links, angles="relative", unknown=("m3",)))


def test_everywhere_is_the_sum_of_the_coefficients():
    """T(q) = [[a + b cos q + c sin 2q]]: the hook's bound |a| + |b| + |c| (up to rounding),
    ≥ the sup |a| + |b| (q = 0, same signs) — a closed form the flattening reaches."""
    a, b, c = 0.75, 1.5, -0.25
    coef = np.zeros((1, 5))
    coef[0, [0, 1, 4]] = a, b, c
    arr = TrigArray(1, np.array([0]), np.array([[2]]), coef, np.array([1e-15]))
    bound = _Enclosure(TrigTensor("c_g", arr, (1, 1))).everywhere()
    assert abs(a) + abs(b) + abs(c) + 1e-15 <= bound <= (abs(a) + abs(b) + abs(c)) * (1 + 1e-10)


@pytest.mark.parametrize("name", ["alpha_M", "c1", "c2", "c_g"])
def test_a_stopped_tensor_search_is_bounded_by_the_hook(name):
    """A trig q-box search stopped at once (deadline past): finite bound ≥ the hook's, ≥ the
    value the full search attains, not converged."""
    tensor = trig_tensors(_relative_arm(), sums=True)[name]
    full = certify_tensor(tensor, rtol=1e-3, budget=100_000)
    stopped = certify_tensor(
        tensor, rtol=1e-3, budget=100_000, deadline=time.monotonic() - 1.0, batch=1
    )
    assert full.converged and not stopped.converged
    assert stopped.boxes < 3**tensor.array.d  # starting boxes left out
    everywhere = _Enclosure(tensor).everywhere()
    assert math.isfinite(stopped.upper) and stopped.upper >= everywhere
    assert everywhere >= full.attained and stopped.upper >= stopped.attained


@pytest.mark.parametrize("pieces", [1, 7, 128])
def test_tiled_starting_boxes_give_the_same_certified_sup(pieces):
    """sup over [0, 10] of sin(3t)·e^(−t/10) is at tan 3t = 30: (30/√901)·e^(−atan(30)/30)."""
    t = ca.SX.sym("t")
    expr = ca.sin(3 * t) * ca.exp(-0.1 * t)
    obj = bb.Objective(
        "wave", t, expr, ca.SX.sym("p", 0), np.zeros(0), np.zeros(1), np.array([10.0])
    )
    tiles = bb._Tiles.of(obj, pieces)
    assert tiles.lower[0, 0] == 0.0 and tiles.upper[0, -1] == 10.0
    assert np.array_equal(tiles.lower[0, 1:], tiles.upper[0, :-1])  # no gap between tiles
    res = bb.maximize(obj, rtol=1e-6, pieces=pieces)
    sup = 30 / math.sqrt(901) * math.exp(-math.atan(30) / 30)
    assert res.converged and res.attained <= sup <= res.upper <= sup * (1 + 2e-6)


class _Clock:
    """A fake time.monotonic: a call of the enclosure costs 1 + 0.01·columns 'seconds'."""

    def __init__(self) -> None:
        self.now = 0.0

    def monotonic(self) -> float:
        return self.now


def test_calls_sized_to_end_by_the_deadline(monkeypatch):
    """With a cost of 1 per call + 0.01 per box, the pieces grow (×4 at most) and no call is
    started that the cost model says would end past the deadline: the search stops just
    before it, its bound still ≥ the sup 1."""
    clock = _Clock()
    monkeypatch.setattr(bb, "time", clock)
    obj = _sin_cos()
    calls: list[int] = []

    def enclose(lo, hi):
        calls.append(lo.shape[1])
        clock.now += 1.0 + 0.01 * lo.shape[1]
        return obj.enclose(lo, hi)

    res = bb.search(enclose, _grid_boxes(obj), rtol=1e-12, atol=0.0, batch=4096, deadline=20.0)
    assert calls[0] == bb.FIRST_PIECE
    assert all(b <= bb.GROWTH * a for a, b in zip(calls, calls[1:], strict=False))
    assert not res.converged and res.upper >= 1.0 >= res.target
    # fixed = the quickest call (1.04 for 4 boxes) over-, the marginal cost underestimates
    # by ≤ 0.04·(GROWTH − 1): no call ends later than that past the deadline, and the
    # search stops only once not even one pair of children (≈ 1.06) fits in what is left
    assert 20.0 - 1.1 <= clock.now <= 20.0 + 0.04 * (bb.GROWTH - 1)


def test_the_hook_caps_every_starting_box():
    """f = x(2 − x) + (x − 1)² − 1 is 0 everywhere but its enclosures are not (the dependency of
    interval arithmetic): with the hook's valid bound 0 no box's bound is above it."""
    x = ca.SX.sym("x", 1)
    obj = bb.Objective(
        "zero",
        x,
        x[0] * (2 - x[0]) + (x[0] - 1) ** 2 - 1,
        ca.SX.sym("p", 0),
        np.zeros(0),
        -np.ones(1),
        np.ones(1),
    )
    boxes = types.SimpleNamespace(
        name="zero", lower=np.array([[-1.0, 0.0]]), upper=np.array([[0.0, 1.0]]), active=obj.active
    )
    plain = bb.search(_Hooked(obj, bound=None), boxes, rtol=1e-9, budget=2, batch=1)
    capped = bb.search(_Hooked(obj, bound=0.0), boxes, rtol=1e-9, budget=2, batch=1)
    assert plain.upper > 0.0 and capped.upper == 0.0
