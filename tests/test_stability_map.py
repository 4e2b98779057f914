"""Stability maps (issue 25): the exact boundary against closed forms and an independent count.

Independent numbers:

* the single-delay chugging loop ``theta s + 1 + a e^{-s tau} = 0`` (tests/data/chugging.yaml):
  the D-decomposition curve in the (a, tau) plane -- for a > 1 the first crossing at
  ``omega = sqrt(a^2 - 1)/theta``, ``tau = (pi - atan(theta omega))/omega`` -- and its rightmost
  root by the principal branch of the Lambert W function (``scipy.special.lambertw``);
* its Padé P1,1 model ``(theta s + 1)(1 + s tau/2) + a (1 - s tau/2) = 0``, a quadratic: a pair
  on the axis where the middle coefficient vanishes, ``tau = 2 theta/(a - 1)``, at
  ``omega^2 = 2 (1 + a)/(theta tau)``;
* the two-delay loop ``theta s + 1 + a e^{-s tau1} + b e^{-s tau2}``
  (tests/data/chugging_two_delays.yaml): the number of right-half-plane roots by the argument
  principle on a densely sampled contour written here (every such root has
  ``|s| <= (1 + |a| + |b|)/theta``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import lambertw

from selector.analysis.continuation import trace
from selector.batch.stability_map import (NOT_DECIDED, STABLE, UNSTABLE, MapCriterion, Plane,
                                          approximated_map, exact_map, parse_axis, run_map)
from selector.cli import main
from selector.errors import InputError
from selector.model import load_engine
from selector.spec import ScoringSpec

DATA = Path(__file__).parent / "data"
CHUG = str(DATA / "chugging.yaml")
TWO = str(DATA / "chugging_two_delays.yaml")
THETA = 0.002
FMAX = 250.0          # the box |Im s| <= 1.2 * 2 pi * 250 holds the crossings (115..225 Hz)


def exact_tau(a):
    """The D-decomposition curve of theta s + 1 + a e^{-s tau}: first crossing, a > 1."""
    w = np.sqrt(a ** 2 - 1) / THETA
    return (np.pi - np.arctan(THETA * w)) / w, w


def pade11_tau(a):
    """P1,1 model: tau = 2 theta/(a - 1), omega^2 = 2 (1 + a)/(theta tau)."""
    tau = 2 * THETA / (a - 1)
    return tau, np.sqrt(2 * (1 + a) / (THETA * tau))


@pytest.fixture(scope="module")
def chug():
    plane = Plane.of(CHUG, parse_axis("a:1.2:3:4", CHUG), parse_axis("tau:0.5e-3:3e-3:4", CHUG))
    return plane, exact_map(plane, FMAX)


def test_chugging_boundary_is_the_d_decomposition_curve(chug):
    plane, m = chug
    assert len(m.curves) == 1 and m.unresolved == 0
    c = m.curves[0]
    assert c.kind == "crossing" and c.ends == ("edge", "edge") and len(c.x) > 20
    tau, w = exact_tau(c.x)
    assert np.max(np.abs(c.y - tau) / tau) < 1e-6
    assert np.max(np.abs(2 * np.pi * c.f_hz - w) / w) < 1e-6
    # it runs from the top edge (tau = 3 ms, at the a solving the closed form) to a = 3
    a_top = brentq(lambda a: exact_tau(a)[0] - 3e-3, 1.01, 3.0, xtol=1e-14)
    ends = sorted([(c.x[0], c.y[0]), (c.x[-1], c.y[-1])])
    assert abs(ends[0][0] - a_top) < 1e-6 * a_top and abs(ends[0][1] - 3e-3) < 1e-12
    assert abs(ends[1][0] - 3.0) < 1e-12 and abs(ends[1][1] - exact_tau(3.0)[0]) < 1e-9


def test_chugging_verdicts_and_abscissa_are_lambert_w(chug):
    plane, m = chug
    xs, ys = plane.x.values, plane.y.values
    box = 1.2 * 2 * np.pi * FMAX
    checked = 0
    for j, tau in enumerate(ys):
        for i, a in enumerate(xs):
            s0 = -1 / THETA + complex(lambertw(-(a * tau / THETA) * np.exp(tau / THETA), 0)) / tau
            want = STABLE if s0.real < 0 else UNSTABLE
            assert m.verdicts[j, i] == want, (a, tau, s0)
            if abs(s0.imag) <= box:                   # the rightmost root is in the band's box
                assert abs(m.abscissa[j, i] - s0.real) <= 1e-7 * abs(s0), (a, tau)
                checked += 1
    assert checked >= 8


def test_pade11_boundary_displacement_and_disagreements_closed_form(chug):
    plane, m = chug
    am = approximated_map(plane, FMAX, m, "all P1,1", {"tau": "P1,1"})
    assert len(am.curves) == 1
    c = am.curves[0]
    tau, w = pade11_tau(c.x)
    assert np.max(np.abs(c.y - tau) / tau) < 1e-6
    assert np.max(np.abs(2 * np.pi * c.f_hz - w) / w) < 1e-6
    # the displacement: Hausdorff distance (max-norm, unit square) of the two closed forms
    def unit(a, t):
        return np.c_[(a - 1.2) / 1.8, (t - 0.5e-3) / 2.5e-3]
    a_e = np.linspace(brentq(lambda a: exact_tau(a)[0] - 3e-3, 1.01, 3.0), 3.0, 1500)
    a_p = np.linspace(1 + 2 * THETA / 3e-3, 3.0, 1500)
    E, P = unit(a_e, exact_tau(a_e)[0]), unit(a_p, pade11_tau(a_p)[0])
    D = np.max(np.abs(E[:, None, :] - P[None, :, :]), axis=2)
    hausdorff = max(D.min(axis=1).max(), D.min(axis=0).max())
    assert abs(am.displacement.distance - hausdorff) < 2e-3
    # grid points where the verdicts differ, from the two closed forms
    want = set()
    for j, t in enumerate(plane.y.values):
        for i, a in enumerate(plane.x.values):
            if (t < exact_tau(a)[0]) != (t < pade11_tau(a)[0]):
                want.add((i, j))
    assert set(am.disagreements) == want and want


def rhp_count(a, b, tau1, tau2, n=60_001):
    """Roots of theta s + 1 + a e^{-s tau1} + b e^{-s tau2} with Re s > 0: the winding number
    along the half-disc Re s >= 0, |s| <= R (every such root inside), densely sampled."""
    R = (1 + abs(a) + abs(b)) / THETA * 1.05
    h = lambda s: THETA * s + 1 + a * np.exp(-s * tau1) + b * np.exp(-s * tau2)
    axis = 1j * np.linspace(R, -R, n)                                   # down the axis
    arc = R * np.exp(1j * np.linspace(-np.pi / 2, np.pi / 2, n))         # back round the right
    z = h(np.r_[axis, arc[1:]])
    return int(round(np.sum(np.diff(np.unwrap(np.angle(z)))) / (2 * np.pi)))


def test_two_delay_verdicts_against_the_argument_principle():
    plane = Plane.of(TWO, parse_axis("a:0.2:2:5", TWO), parse_axis("tau1:0.5e-3:4e-3:5", TWO))
    m = exact_map(plane, FMAX)
    b, tau2 = 0.6, 0.0015
    n_unstable = 0
    for j, t1 in enumerate(plane.y.values):
        for i, a in enumerate(plane.x.values):
            k = rhp_count(a, b, t1, tau2)
            assert m.verdicts[j, i] != NOT_DECIDED
            assert (m.verdicts[j, i] == STABLE) == (k == 0), (a, t1, k)
            n_unstable += k > 0
    assert 0 < n_unstable < 25
    # every curve point is a root on the axis, to rounding (|h(j w)| against its scale)
    assert m.curves and m.unresolved == 0
    for c in m.curves:
        s = 2j * np.pi * c.f_hz
        h = THETA * s + 1 + c.x * np.exp(-s * c.y) + b * np.exp(-s * tau2)
        assert np.max(np.abs(h) / (THETA * np.abs(s) + 1 + c.x + b)) < 1e-9


def test_trace_closes_a_loop():
    # the circle u0^2 + u1^2 = 1 on the plane u2 = u0 (a closed curve in 3-D)
    F = lambda u: np.array([u[0] ** 2 + u[1] ** 2 - 1, u[2] - u[0]])
    tr = trace(F, [1.0, 0.0, 1.0], [-5] * 3, [5] * 3, h_max=0.05)
    assert tr.closed
    assert np.allclose(tr.points[:, 0] ** 2 + tr.points[:, 1] ** 2, 1, atol=1e-10)
    arc = np.sum(np.linalg.norm(np.diff(tr.points, axis=0), axis=1))
    A, B = np.sqrt(2), 1.0                            # an ellipse: Ramanujan's perimeter
    perimeter = np.pi * (3 * (A + B) - np.sqrt((3 * A + B) * (A + 3 * B)))
    assert -5e-3 < perimeter - arc < 5e-3


@pytest.mark.slow
def test_map_tolerance_selects_a_set_that_keeps_the_boundary(chug):
    plane, m = chug
    eng = load_engine(CHUG)
    spec = ScoringSpec.for_engine(eng, {"fmax": 100.0})   # gains scored below the crossings
    free, sel0, _ = run_map(plane, spec)
    held, sel, _ = run_map(plane, spec, map_tol=0.01)
    base, kept = free.model("selected"), held.model("selected")
    assert base.displacement.distance > 0.01           # the gain criterion alone moves it
    assert kept.displacement.distance <= 0.01 and not kept.disagreements
    assert sel.added_states > sel0.added_states and sel.feasible
    assert sel.criteria["map"]["ok"] is True
    # the set the gains chose alone fails the criterion (the exact map of the fixture: the
    # same plane and verdicts, another band)
    crit = MapCriterion(plane, 100.0, m, 0.01)
    assert not crit(sel0.selection_map) and crit(sel.selection_map)
    assert held.model("delays dropped").displacement.distance is None


def _one_line_error(capsys, argv, *mentions):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    for s in mentions:
        assert s in err[0], (s, err[0])


@pytest.mark.parametrize("x, mentions", [
    ("nope:1:2:3", ("--x", "'nope'", "delays: tau")),
    ("a:2:1:3", ("--x", "TO must be above FROM")),
    ("a:1:2:500", ("--x", "N must be 2..201", "500")),
    ("a:1:x%:3", ("--x", "TO", "'x%'")),
    ("a:1", ("--x", "NAME:FROM:TO[:N]")),
    ("tau:0:1e-3:3", ("--x", "delay 'tau' must stay > 0 s")),
])
def test_bad_axes_are_one_line_errors(capsys, x, mentions):
    _one_line_error(capsys, ["map", CHUG, "--x", x, "--y", "theta:1e-3:3e-3:3"], *mentions)


def test_parse_axis_relative_forms():
    ax = parse_axis("tau:80%:120%:3", CHUG)
    assert ax.kind == "delays" and ax.nominal == 0.003
    assert np.allclose(ax.values, [0.0024, 0.003, 0.0036], rtol=1e-15)
    ax = parse_axis("a:50%:100%", CHUG)               # an expression entry, evaluated: 0.8
    assert ax.kind == "parameters" and ax.n == 11 and ax.hi == 0.8 and ax.lo == 0.4
    with pytest.raises(InputError, match="map axis: N must be an integer"):
        parse_axis("a:1:2:x", CHUG)


@pytest.mark.slow
def test_cli_map_json_and_figure(tmp_path, capsys):
    out = tmp_path / "m.json"
    code = main(["map", CHUG, "--x", "a:1.2:3:4", "--y", "tau:0.5e-3:3e-3:4", "--fmax", "250",
                 "--json", str(out), "--plots", str(tmp_path / "fig"), "--report",
                 str(tmp_path / "rep"), "-q"])
    assert code == 0
    doc = json.loads(out.read_text())
    mp = doc["map"]
    assert mp["format"] == "selector-map/1" and mp["x"]["name"] == "a"
    assert len(mp["exact"]["verdicts"]) == 4 and len(mp["exact"]["verdicts"][0]) == 4
    labels = [m["label"] for m in mp["approximated"]]
    assert labels[:3] == ["selected", "delays dropped", "all P1,1"]
    c = mp["exact"]["curves"][0]
    tau, _ = exact_tau(np.array(c["x"]))
    assert np.max(np.abs(np.array(c["y"]) - tau) / tau) < 1e-6
    assert (tmp_path / "fig" / "map.png").stat().st_size > 10_000
    report = (tmp_path / "rep" / "report.md").read_text()
    assert "## Stability map" in report and "(map.png)" in report
    assert (tmp_path / "rep" / "map.png").exists()
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads((Path(__file__).parents[1] / "docs" / "selection.schema.json").read_text())
    errors = list(jsonschema.Draft202012Validator(schema).iter_errors(doc))
    assert not errors, [e.message[:200] for e in errors]
    bad = json.loads(json.dumps(doc))
    bad["map"]["exact"]["verdicts"][0][0] = "stableish"
    assert list(jsonschema.Draft202012Validator(schema).iter_errors(bad))


def _sweep(tmp_path, block: str) -> str:
    p = tmp_path / "sweep.yaml"
    p.write_text(f"engine: {CHUG}\nparameters:\n  theta: {{of_nominal: [95, 105]}}\n"
                 f"settings: {{fmax: 100}}\n{block}")
    return str(p)


@pytest.mark.parametrize("block, mentions", [
    ("map: [a, tau]\n", ("key 'map'", "must be a mapping")),
    ("map: {x: 'a:1.2:3:3'}\n", ("key 'map'",)),
    ("map: {x: 'a:1.2:3:3', y: 'nope:1:2:3'}\n", ("key 'map.y'", "'nope'")),
])
def test_sweep_map_block_errors(tmp_path, capsys, block, mentions):
    _one_line_error(capsys, ["map", "--sweep", _sweep(tmp_path, block)], *mentions)


def test_map_needs_axes_or_a_map_block(tmp_path, capsys):
    _one_line_error(capsys, ["map", "--sweep", _sweep(tmp_path, ""), "--y", "a:1:2:3"],
                    "--x NAME:FROM:TO[:N] is required", "no 'map:' block")
    _one_line_error(capsys, ["map", CHUG, "--sweep", _sweep(tmp_path, "")], "not both")


@pytest.mark.slow
def test_sweep_robust_set_keeps_the_boundary(tmp_path, chug):
    """The robust search over the sweep's variants asks the map criterion: its set keeps the
    boundary within 1 %, which P2,2 (what the gains alone need at 100 Hz) does not."""
    plane, m = chug
    from selector.batch import BatchSettings, read_sweep
    sweep = read_sweep(_sweep(tmp_path, "map: {x: 'a:1.2:3:4', y: 'tau:0.5e-3:3e-3:4'}\n"))
    spec = ScoringSpec.for_engine(load_engine(CHUG), {"fmax": 100.0})
    smap, sel, batch = run_map(plane, spec, map_tol=0.01, sweep=sweep,
                               batch_settings=BatchSettings().merged(sweep.settings))
    robust = smap.model("robust")
    assert batch.robust.feasible and len(batch.variants) == 2
    assert robust.displacement.distance <= 0.01 and not robust.disagreements
    assert not MapCriterion(plane, 100.0, m, 0.01)({"tau": "P2,2"})


@pytest.mark.slow
def test_exact_grid_on_a_dask_cluster_is_the_inline_one(chug):
    distributed = pytest.importorskip("distributed")
    from selector.executor import DaskPool
    plane, m = chug
    small = Plane.of(CHUG, parse_axis("a:1.2:3:3", CHUG), parse_axis("tau:0.5e-3:3e-3:3", CHUG))
    with distributed.LocalCluster(processes=False, n_workers=1, threads_per_worker=2,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client, DaskPool(client) as pool:
        on_dask = exact_map(small, FMAX, pool)
    inline = exact_map(small, FMAX)
    assert np.array_equal(on_dask.verdicts, inline.verdicts)
    assert np.allclose(on_dask.abscissa, inline.abscissa, rtol=1e-12, equal_nan=True)
    assert len(on_dask.curves) == len(inline.curves) == 1
    assert np.allclose(on_dask.curves[0].y, inline.curves[0].y, rtol=1e-12)


def test_further_named_criteria_are_asked_after_the_spec_ones():
    """select(criteria=...) asks a named criterion of the gain-feasible sets in turn (the
    mechanism --map-tol uses): one that refuses every set of order < 3 moves the answer from
    the gains' own choice to an order-3 set, and the verdict is in Selection.criteria."""
    from selector.selection import select

    class Verdict:
        def __init__(self, ok):
            self.ok, self.message = ok, "order >= 3" if ok else "order < 3"

        def __bool__(self):
            return self.ok

        def to_dict(self):
            return {"ok": self.ok, "message": self.message}

    eng = load_engine(CHUG)
    spec = ScoringSpec.for_engine(eng, {"fmax": 100.0})
    asked = []

    def order3(selection_map):
        a = selection_map["tau"]
        asked.append(a.name)
        return Verdict(a.order >= 3)

    plain = select(eng, spec, comparisons=None)
    held = select(eng, spec, comparisons=None, criteria=[("order", order3)])
    assert plain.added_states == 2 and held.added_states == 3 and held.feasible
    assert held.criteria["order"] == {"ok": True, "message": "order >= 3"}
    assert "stability" in held.criteria                      # the spec's own, asked first
    assert asked and all(n != "none" for n in asked)         # asked of gain-feasible sets only


def test_a_real_root_boundary_is_the_line_of_det_m_at_zero(tmp_path):
    """x' + x - a x(t - tau) = v: a real root crosses at s = 0 where 1 - a = 0 (for a > 1 a
    positive real root; for |a| < 1 stable whatever the delay), so the boundary is the line
    a = 1; F(0) = 1 for every approximant, so the P1,1 model's boundary is the same line."""
    f = tmp_path / "static.yaml"
    f.write_text("name: static\nparameters: {a: 0.5}\ndelays: {tau: 0.002}\nvariables: [x]\n"
                 "inputs: [v]\nequations:\n  e: \"der(x) + x - a * x(t - tau) = v\"\n"
                 "channels:\n  W: {output: x, input: v}\n")
    plane = Plane.of(f, parse_axis("a:0.5:1.5:4", f), parse_axis("tau:1e-3:3e-3:3", f))
    m = exact_map(plane, 50.0)
    assert m.verdicts.tolist() == [[STABLE, STABLE, UNSTABLE, UNSTABLE]] * 3
    assert len(m.curves) == 1 and m.curves[0].kind == "real"
    c = m.curves[0]
    assert np.allclose(c.x, 1.0, atol=1e-9) and np.all(c.f_hz == 0)
    assert sorted([c.y[0], c.y[-1]]) == pytest.approx([1e-3, 3e-3], abs=1e-12)
    am = approximated_map(plane, 50.0, m, "all P1,1", {"tau": "P1,1"})
    assert am.displacement.distance < 1e-8 and not am.disagreements
