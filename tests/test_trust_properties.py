"""Property tests of the verdicts (issue 21), on random small engines: 2-4 delays, retarded and
neutral, stable and unstable.

* no verdict is UNSTABLE without a right-half-plane root, checked here on the closed form
  ``det M(z) = 0`` by numpy (not by the tool's solver);
* the selected set's approximated verdict equals the exact verdict whenever both are decided;
* ``--check`` after a small perturbation exits 0 exactly when the locked set still meets the
  tolerance and the agreement and no cheaper set passes -- the drift alone never fails it.
"""

import json

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

from conftest import run_cli


@st.composite
def engines(draw):
    """A YAML engine: a chain of lags, each fed by the previous one's delayed output, the last
    one fed back with gain ``k`` (sign and size decide stability); optionally an algebraic
    variable with a delayed self-coupling ``c g(t - tau_0)`` (neutral for c != 0)."""
    n = draw(st.integers(2, 4))
    taus = [draw(st.sampled_from([0.001, 0.002, 0.003, 0.004])) for _ in range(n)]
    thetas = [draw(st.sampled_from([0.002, 0.004, 0.008])) for _ in range(n)]
    k = draw(st.sampled_from([-2.5, -1.5, -0.6, 0.4, 0.9, 1.6]))
    neutral = draw(st.booleans())
    c = draw(st.sampled_from([0.5, 1.3])) if neutral else 0.0
    eqs, variables = {}, [f"x{i}" for i in range(n)]
    drive = "g" if neutral else "u"
    eqs["lag0"] = f"{thetas[0]:g} * der(x0) + x0 = {drive} - ({k:g}) * x{n - 1}(t - d0)"
    for i in range(1, n):
        eqs[f"lag{i}"] = f"{thetas[i]:g} * der(x{i}) + x{i} = x{i - 1}(t - d{i})"
    if neutral:
        variables.append("g")
        eqs["inj"] = f"g = u - 0.3 * x0 + {c:g} * g(t - d0)"
    lines = ["name: random", "delays: {" + ", ".join(f"d{i}: {t:g}" for i, t in
                                                     enumerate(taus)) + "}",
             "variables: [" + ", ".join(variables) + "]", "inputs: [u]", "equations:"]
    lines += [f'  {k_}: "{v}"' for k_, v in eqs.items()]
    lines += ["channels:", f"  W: {{output: x{n - 1}, input: u}}",
              "selection: {fmax: 40, tolerance: 0.05, max_order: 4}"]
    return "\n".join(lines) + "\n"


def _det_residual(engine, z):
    """|det M(z)| relative to the product of the row norms of M(z) (Hadamard's bound)."""
    D, B, C, S = (np.asarray(x, float) for x in (engine.D, engine.B, engine.C, engine.S))
    M = z * D + B + C @ np.diag(np.exp(-z * np.asarray(engine.link_tau))) @ S
    return abs(np.linalg.det(M)) / np.prod(np.linalg.norm(M, axis=1))


@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(text=engines())
def test_verdicts_agree_and_unstable_has_a_root(tmp_path, text):
    from selector.model import load_engine
    path = tmp_path / "e.yaml"
    path.write_text(text)
    js = tmp_path / "e.json"
    rc, out, err = run_cli([str(path), "--spectrum", "--json", str(js), "--time-limit", "5"])
    assert rc in (0, 1), err
    doc = json.loads(js.read_text())
    sp = doc["spectrum"]
    exact = sp["exact_verdict"]
    if exact["verdict"] == "unstable":
        assert exact["rhp_roots"]
        eng = load_engine(path)
        for r in exact["rhp_roots"]:
            assert r["re"] > 0
            assert _det_residual(eng, complex(r["re"], r["im"])) < 1e-8
    if "UNSTABLE" in out + err:
        assert exact["verdict"] == "unstable" or sp["approximated_verdict"] == "unstable" \
            or "parasitic" in out
    decided = exact["verdict"] != "not decided" and sp["approximated_verdict"] != "not decided"
    if rc == 0 and decided:
        assert sp["approximated_verdict"] == exact["verdict"]


@settings(max_examples=5, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(text=engines(), scale=st.sampled_from([0.97, 1.02, 1.05]))
def test_check_after_a_small_change_fails_only_for_a_reason(tmp_path, text, scale):
    path = tmp_path / "e.yaml"
    path.write_text(text)
    lock = tmp_path / "e.lock.json"
    rc, out, _ = run_cli([str(path), "--lock", str(lock), "-q", "--time-limit", "5"])
    if rc != 0 or not lock.exists():
        return                                           # infeasible: nothing to lock
    # every delay a few per cent longer or shorter
    head, rest = text.split("delays: {", 1)
    body, tail = rest.split("}", 1)
    body = ", ".join(f"{kv.split(':')[0]}: {float(kv.split(':')[1]) * scale:.6g}"
                     for kv in body.split(","))
    path.write_text(head + "delays: {" + body + "}" + tail)
    rc, out, err = run_cli([str(path), "--check", str(lock), "--time-limit", "5"])
    assert rc in (0, 1), err
    if rc == 1:
        reasons = ("no longer meets the tolerance", "breaks the stability agreement",
                   "a selection with fewer states now meets")
        assert any(r in out for r in reasons), out
        assert "do not reproduce" not in out and "scoring changed" not in out
    else:
        assert "OK: the locked selection" in out
