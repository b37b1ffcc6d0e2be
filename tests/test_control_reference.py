"""Reference test of the Rust control core against python-control and scipy.

The Rust `theory` binary (crate `control`) is driven through its JSON interfaces:

* ``theory dlqr --json '{"a":..,"b":..,"q":..,"r":..,"n":..}'`` -> K, S, closed-loop eigenvalues,
* ``theory zoh --json '{"a":..,"b":..,"h":..}'`` -> A_d, B_d,
* ``theory --scenario .. --law .. --format json`` -> the per-tick prediction.

K and S must match ``control.dlqr`` to 1e-9 relative on a spread of systems (random stabilisable
2-4 state, 1-2 input systems from a fixed seed, plus the ankle / falling body at several periods,
with and without a cross term N); ZOH must match ``scipy.signal.cont2discrete(method="zoh")``.

This file builds nothing. The binary is the harness's (``harness.binary``: ``$STACK_BIN_DIR``,
default ``<repo>/target/release``); if it is missing the tests are skipped, unless
``STACK_REQUIRE_BINS`` is set (as in CI), in which case they fail.
"""

import json

import control
import numpy as np
import pytest
from scipy.signal import cont2discrete

from harness import Stack, binary

RTOL = 1e-9
H30 = 1.0 / 30.0


@pytest.fixture(scope="module")
def theory():
    """The harness stack the `theory` runs of this module are children of."""
    binary("theory")  # skips (or fails) the module here when it is not built
    s = Stack()
    yield s
    s.close()


def run(theory, *args, stdin=None, expect_rc=0):
    p = theory.run("theory", "theory", *args, input=stdin, timeout=60).completed()
    assert p.returncode == expect_rc, (
        f"theory {' '.join(args)} -> rc {p.returncode}\nstdout: {p.stdout}\nstderr: {p.stderr}"
    )
    return p


def rust_dlqr(theory, a, b, q, r, n=None):
    doc = {"a": np.asarray(a).tolist(), "b": np.asarray(b).tolist(),
           "q": np.asarray(q).tolist(), "r": np.atleast_2d(r).tolist()}
    if n is not None:
        doc["n"] = np.asarray(n).tolist()
    out = json.loads(run(theory, "dlqr", "--json", json.dumps(doc)).stdout)
    eig = np.array([complex(z["re"], z["im"]) for z in out["eigenvalues"]])
    return np.array(out["k"]), np.array(out["s"]), eig, out


def rust_zoh(theory, a, b, h):
    doc = {"a": np.asarray(a).tolist(), "b": np.asarray(b).tolist(), "h": h}
    out = json.loads(run(theory, "zoh", stdin=json.dumps(doc)).stdout)
    return np.array(out["a_d"]), np.array(out["b_d"])


def scipy_zoh(a, b, h):
    n, m = np.shape(b)
    ad, bd, *_ = cont2discrete((a, b, np.eye(n), np.zeros((n, m))), h, method="zoh")
    return ad, bd


def assert_rel(actual, expected, what):
    actual = np.asarray(actual, dtype=float)
    expected = np.asarray(expected, dtype=float)
    assert actual.shape == expected.shape, f"{what}: shape {actual.shape} != {expected.shape}"
    scale = max(np.abs(expected).max(), 1e-300)
    err = np.abs(actual - expected).max() / scale
    assert err <= RTOL, f"{what}: relative error {err:.3e} > {RTOL:g}\n{actual}\nvs\n{expected}"


def controllable(a, b):
    n = a.shape[0]
    blocks = [b]
    for _ in range(n - 1):
        blocks.append(a @ blocks[-1])
    sv = np.linalg.svd(np.hstack(blocks), compute_uv=False)
    return sv[-1] / sv[0] > 1e-3


# ---------------------------------------------------------------- the systems

def random_systems():
    rng = np.random.default_rng(20240603)
    cases = []
    while len(cases) < 24:
        i = len(cases)
        n = 2 + i % 3
        m = 1 + (i // 3) % 2
        a = rng.standard_normal((n, n))
        a *= rng.uniform(0.5, 1.4) / max(abs(np.linalg.eigvals(a)))
        b = rng.standard_normal((n, m))
        if not controllable(a, b):
            continue
        l = rng.standard_normal((n + m, n + m))
        w = l @ l.T + 0.2 * np.eye(n + m)
        q, r, nn = w[:n, :n], w[n:, n:], w[:n, n:]
        if i % 4 == 3:
            # Singular Q = CᵀC (output weighting), no cross term.
            c = rng.standard_normal((1, n))
            q, nn = c.T @ c, None
        elif i % 2 == 0:
            nn = None
        cases.append((f"random{i}_n{n}_m{m}{'_N' if nn is not None else ''}", a, b, q, r, nn))
    return cases


def plant_systems():
    cases = []
    plants = {
        "ankle_physical": (np.array([[0.0, 1.0], [9.81, 0.0]]), np.array([[0.0], [1.0]])),
        "ankle_normalised": (np.array([[0.0, 1.0], [1.0, 0.0]]), np.array([[0.0], [1.0]])),
        "ankle_m2_l0.5": (np.array([[0.0, 1.0], [9.81 / 0.5, 0.0]]), np.array([[0.0], [1.0 / (2 * 0.25)]])),
        "falling_body_b1": (np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])),
        "falling_body_b-2.5": (np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [-2.5]])),
    }
    for name, (a, b) in plants.items():
        for h in (H30, 1.0 / 60.0, 0.01, 0.1):
            ad, bd = scipy_zoh(a, b, h)
            cases.append((f"{name}_h{h:.4g}_CtC", ad, bd, np.diag([1.0, 0.0]), np.array([[1.0]]), None))
            cases.append((f"{name}_h{h:.4g}_N", ad, bd, np.diag([1.0, 0.1]), np.array([[0.5]]),
                          np.array([[0.2], [0.05]])))
    return cases


ALL_SYSTEMS = random_systems() + plant_systems()


def test_spread_is_wide_enough():
    assert len(random_systems()) >= 20
    assert sum(1 for c in ALL_SYSTEMS if c[5] is not None) >= 10
    assert {c[1].shape[0] for c in ALL_SYSTEMS} == {2, 3, 4}
    assert {c[2].shape[1] for c in ALL_SYSTEMS} == {1, 2}


@pytest.mark.parametrize("name,a,b,q,r,n", ALL_SYSTEMS, ids=[c[0] for c in ALL_SYSTEMS])
def test_dlqr_matches_python_control(theory, name, a, b, q, r, n):
    if n is None:
        k_ref, s_ref, e_ref = control.dlqr(a, b, q, r)
    else:
        k_ref, s_ref, e_ref = control.dlqr(a, b, q, r, n)
    k, s, e, out = rust_dlqr(theory, a, b, q, r, n)
    assert_rel(k, k_ref, f"{name}: K")
    assert_rel(s, s_ref, f"{name}: S")
    assert np.allclose(np.sort_complex(e), np.sort_complex(np.asarray(e_ref)), rtol=1e-8, atol=1e-9)
    assert np.all(np.abs(e) < 1.0)
    assert out["residual"] < 1e-11


def test_known_gains(theory):
    ad, bd = scipy_zoh(np.array([[0.0, 1.0], [1.0, 0.0]]), np.array([[0.0], [1.0]]), H30)
    k, _, e, _ = rust_dlqr(theory, ad, bd, np.diag([1.0, 0.0]), 1.0)
    assert np.allclose(k, [[2.36336, 2.15780]], atol=5e-6)
    assert np.allclose(np.abs(e), 0.964040, atol=1e-6)


# ---------------------------------------------------------------- ZOH

def zoh_systems():
    rng = np.random.default_rng(7)
    cases = [
        ("ankle_normalised", np.array([[0.0, 1.0], [1.0, 0.0]]), np.array([[0.0], [1.0]]), H30),
        ("ankle_physical", np.array([[0.0, 1.0], [9.81, 0.0]]), np.array([[0.0], [1.0]]), H30),
        ("falling_body", np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [-1.0]]), H30),
        ("ankle_physical_h1", np.array([[0.0, 1.0], [9.81, 0.0]]), np.array([[0.0], [1.0]]), 1.0),
    ]
    for i in range(12):
        n, m = 2 + i % 3, 1 + i % 2
        h = [H30, 0.01, 0.3, 2.0][i % 4]
        cases.append((f"random{i}", rng.standard_normal((n, n)), rng.standard_normal((n, m)), h))
    return cases


@pytest.mark.parametrize("name,a,b,h", zoh_systems(), ids=[c[0] for c in zoh_systems()])
def test_zoh_matches_scipy(theory, name, a, b, h):
    ad, bd = rust_zoh(theory, a, b, h)
    ad_ref, bd_ref = scipy_zoh(a, b, h)
    # scipy's expm is itself accurate to ~1e-13 relative on these.
    np.testing.assert_allclose(ad, ad_ref, rtol=1e-11, atol=1e-12 * np.abs(ad_ref).max())
    np.testing.assert_allclose(bd, bd_ref, rtol=1e-11, atol=1e-12 * np.abs(bd_ref).max())


def test_known_zoh_values_and_paper_typo(theory):
    ad, bd = rust_zoh(theory, [[0, 1], [1, 0]], [[0], [1]], H30)
    assert np.allclose(ad, [[1.000556, 0.033340], [0.033340, 1.000556]], atol=5e-7)
    assert np.allclose(bd.ravel(), [0.000556, 0.033340], atol=5e-7)
    assert abs(bd[0, 0] - 0.005) > 0.004  # the paper prints 0.005; ZOH gives h^2/2
    ad, bd = rust_zoh(theory, [[0, 1], [9.81, 0]], [[0], [1]], H30)
    assert np.allclose(ad, [[1.00545, 0.03339], [0.32759, 1.00545]], atol=5e-6)
    assert np.allclose(bd.ravel(), [0.000556, 0.03339], atol=5e-6)


# ---------------------------------------------------------------- N-joint plants

# A two-link leg-like plant: M q̈ = G q + τ (M SPD, gravity stiffness coupling both joints).
TWO_LINK_M = np.array([[3.2, 1.1], [1.1, 0.6]])
TWO_LINK_G = np.array([[25.0, 6.0], [6.0, 6.0]])


def mechanical_ab(m, g):
    n = m.shape[0]
    minv = np.linalg.inv(m)
    a = np.block([[np.zeros((n, n)), np.eye(n)], [minv @ g, np.zeros((n, n))]])
    b = np.vstack([np.zeros((n, n)), minv])
    return a, b


def semi_implicit_euler(a, b, period, substeps):
    """ODE's integrator as a per-period map: v += h (A_q q + A_v v + B_v u); q += h v."""
    n = a.shape[0] // 2
    h = period / substeps
    aq, av, bv = a[n:, :n], a[n:, n:], b[n:, :]
    eye = np.eye(n)
    phi = np.block([[eye + h * h * aq, h * eye + h * h * av], [h * aq, eye + h * av]])
    gamma = np.vstack([h * h * bv, h * bv])
    ad, bd = np.eye(2 * n), np.zeros_like(gamma)
    for _ in range(substeps):
        bd = phi @ bd + gamma
        ad = phi @ ad
    return ad, bd


def leg_mg(lower=(0.5, 4.0, 0.05), upper=(0.5, 8.0, 0.05), gravity=9.81):
    """M and G of the two-link leg about upright from (length, mass, width) of uniform links:
    centre of mass in the middle, inertia m (l² + w²) / 12 (the formulas of control::leg)."""
    (l1, m1, w1), (l2, m2, w2) = lower, upper
    c1, c2 = l1 / 2, l2 / 2
    i1, i2 = m1 * (l1 ** 2 + w1 ** 2) / 12, m2 * (l2 ** 2 + w2 ** 2) / 12
    m = np.array([[i1 + m1 * c1 ** 2 + i2 + m2 * (l1 ** 2 + c2 ** 2 + 2 * l1 * c2),
                   i2 + m2 * (c2 ** 2 + l1 * c2)],
                  [i2 + m2 * (c2 ** 2 + l1 * c2), i2 + m2 * c2 ** 2]])
    g = gravity * np.array([[m1 * c1 + m2 * l1 + m2 * c2, m2 * c2], [m2 * c2, m2 * c2]])
    return m, g


def mechanical_json(m, g):
    return json.dumps({"name": "two_link", "mass": m.tolist(), "gravity_stiffness": g.tolist()})


# ---------------------------------------------------------------- theory command

def prediction(theory, *args):
    return json.loads(run(theory, *args, "--format", "json").stdout)


def test_prediction_matches_numpy_recursion(theory):
    p = prediction(theory, "--scenario", "ankle", "--law", "lqr", "--q", "1,0", "--r", "1",
                   "--impulse", "0.1", "--seconds", "3")
    ad, bd = scipy_zoh(np.array([[0.0, 1.0], [9.81, 0.0]]), np.array([[0.0], [1.0]]), H30)
    k_ref, _, _ = control.dlqr(ad, bd, np.diag([1.0, 0.0]), 1.0)
    assert_rel(np.array([p["k"]]), k_ref, "theory K")
    np.testing.assert_allclose(p["a_d"], ad, rtol=1e-12)
    x = np.zeros(2)
    samples = p["samples"]
    assert len(samples) == 91
    for n, s in enumerate(samples):
        assert s["tick"] == n
        assert abs(s["t_s"] - n * H30) < 1e-12
        np.testing.assert_allclose([s["theta_rad"], s["velocity_rad_s"]], x, rtol=1e-9, atol=1e-15)
        u = float(-(k_ref @ x)[0])
        imp = 0.1 if n == 0 else 0.0
        assert s["impulse_nm"] == imp
        assert abs(s["torque_nm"] - u) <= 1e-9 * max(1.0, abs(u))
        x = ad @ x + bd[:, 0] * (u + imp)


def test_paper_gain_delay_poles(theory):
    p0 = prediction(theory, "--law", "gains", "--k", "320,25", "--delay-ticks", "0")
    p1 = prediction(theory, "--law", "gains", "--k", "320,25", "--delay-ticks", "1")
    ad, bd = scipy_zoh(np.array([[0.0, 1.0], [9.81, 0.0]]), np.array([[0.0], [1.0]]), H30)
    k = np.array([[320.0, 25.0]])
    rho0 = max(abs(np.linalg.eigvals(ad - bd @ k)))
    rho1 = max(abs(np.linalg.eigvals(np.block([[ad, bd], [-k, np.zeros((1, 1))]]))))
    assert abs(p0["spectral_radius"] - rho0) < 1e-10 and abs(rho0 - 0.586) < 5e-4
    assert abs(p1["spectral_radius"] - rho1) < 1e-10 and abs(rho1 - 1.10) < 5e-3
    assert p0["stable"] and not p1["stable"]


def test_formats_have_enough_digits(theory):
    csv = run(theory, "--law", "lqr", "--impulse", "0.1", "--seconds", "0.5", "--format", "csv").stdout
    lines = [l for l in csv.splitlines() if not l.startswith("#")]
    assert lines[0].split(",")[:4] == ["tick", "t_s", "theta_rad", "velocity_rad_s"]
    row = lines[2].split(",")
    digits = len(row[2].lstrip("-").replace(".", "").split("e")[0].lstrip("0"))
    assert digits >= 6, row
    table = run(theory, "--law", "gains", "--seconds", "0.2").stdout
    assert "A_d" in table and "K: [320.0000000, 25.00000000]" in table


@pytest.mark.parametrize(
    "args",
    [
        ["--law", "pid"],
        ["--law", "servo", "--s", "70"],
        ["--period-s", "-1"],
        ["--law", "lqr", "--r", "0"],
        ["--q", "1,2,3"],
        ["--scenario", "falling_body", "--mass-kg", "2"],
        ["dlqr", "--json", '{"a":[[1,0],[0,2]],"b":[[1],[0]],"q":[[1,0],[0,1]],"r":1}'],
        ["dlqr", "--json", '{"a":[[1]],"b":[[1]],"q":[[1]],"r":-1}'],
        ["dlqr", "--json", "not json"],
        ["--design-model", "rk4"],
        ["--design-model", "ode", "--design-substeps", "0"],
        ["--mechanical", '{"mass": [[1, 2], [2, 1]], "gravity_stiffness": [[0, 0], [0, 0]]}'],
        ["--mechanical", '{"mass": [[1]], "gravity_stiffness": [[1]]}', "--mass-kg", "2"],
        ["--mechanical", mechanical_json(TWO_LINK_M, TWO_LINK_G), "--q", "1,2,3"],
        ["--mechanical", mechanical_json(TWO_LINK_M, TWO_LINK_G), "--impulse", "1,2,3"],
        ["--mechanical", mechanical_json(TWO_LINK_M, TWO_LINK_G), "--scenario", "ankle"],
        ["--scenario", "leg", "--mass-kg", "2"],
        ["--scenario", "leg", "--leg-geometry", '{"upper": {"length_m": 0}}'],
        ["--scenario", "ankle", "--leg-geometry", "{}"],
        ["--scenario", "leg", "--k", "1,2,3,4"],
    ],
)
def test_bad_input_is_one_line_exit_2(theory, args):
    p = run(theory, *args, expect_rc=2)
    assert p.stdout == ""
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0], p.stderr
    assert "panicked" not in p.stderr


def assert_impulse_response(p, ad, bd, impulse_nm):
    """`theory`'s samples are the state-space recursion of A_d, B_d and its gain after one tick
    of `impulse_nm` (joint torques)."""
    k = np.asarray(p["k"])
    x = np.zeros(ad.shape[0])
    for n, s in enumerate(p["samples"]):
        np.testing.assert_allclose(s["position_rad"] + s["velocity_rad_s"], x, rtol=1e-9, atol=1e-14)
        u = -(k @ x)
        np.testing.assert_allclose(s["torque_nm"], u, rtol=1e-9, atol=1e-12)
        imp = np.array(impulse_nm) if n == 0 else np.zeros(len(impulse_nm))
        assert s["impulse_nm"] == imp.tolist()
        x = ad @ x + bd @ (u + imp)


def assert_model_and_gain(p, a, b, design, substeps, q, r, label):
    """`theory`'s continuous and discrete model and its dlqr gain against numpy/scipy and
    python-control; returns the reference A_d, B_d and closed-loop poles."""
    np.testing.assert_allclose(p["a_c"], a, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(p["b_c"], b, rtol=1e-13, atol=1e-13)
    ad, bd = scipy_zoh(a, b, H30) if design == "zoh" else semi_implicit_euler(a, b, H30, substeps)
    assert_rel(p["a_d"], ad, "A_d")
    assert_rel(p["b_d"], bd, "B_d")
    k_ref, _, e_ref = control.dlqr(ad, bd, q, r)
    assert_rel(p["k"], k_ref, f"{label}: K")
    return ad, bd, e_ref


@pytest.mark.parametrize(
    "design,substeps,q,r",
    [
        ("zoh", 1, [1, 1, 0, 0], [1, 1]),
        ("zoh", 1, [10, 5, 1, 0.5], [0.1, 0.3]),
        ("ode", 1, [1, 1, 0, 0], [1, 1]),
        ("ode", 33, [10, 5, 1, 0.5], [0.1, 0.3]),
    ],
)
def test_two_joint_lqr_matches_python_control(theory, design, substeps, q, r):
    p = prediction(theory, "--mechanical", mechanical_json(TWO_LINK_M, TWO_LINK_G), "--law", "lqr",
                   "--q", ",".join(map(str, q)), "--r", ",".join(map(str, r)),
                   "--design-model", design, "--design-substeps", str(substeps),
                   "--impulse", "0,0.1", "--seconds", "2")
    ad, bd, e_ref = assert_model_and_gain(p, *mechanical_ab(TWO_LINK_M, TWO_LINK_G), design, substeps,
                                          np.diag(q), np.diag(r), f"{design}/{substeps}")
    e = np.array([complex(z["re"], z["im"]) for z in p["poles"]])
    assert np.allclose(np.sort_complex(e), np.sort_complex(np.asarray(e_ref)), rtol=1e-8, atol=1e-9)
    # The impulse response is the state-space recursion of that model and gain.
    assert_impulse_response(p, ad, bd, [0.0, 0.1])


def test_one_joint_ode_design_is_semi_implicit_euler(theory):
    p = prediction(theory, "--law", "lqr", "--design-model", "ode")
    a, b = np.array([[0.0, 1.0], [9.81, 0.0]]), np.array([[0.0], [1.0]])
    ad, bd = semi_implicit_euler(a, b, H30, 1)
    np.testing.assert_allclose(np.ravel(p["b_d"]), [H30 ** 2, H30], rtol=1e-15)
    assert_rel(p["a_d"], ad, "A_d")
    k_ref, _, _ = control.dlqr(ad, bd, np.diag([1.0, 0.0]), 1.0)
    assert_rel(np.array([p["k"]]), k_ref, "ode K")
    assert p["design_model"] == "ode" and p["design_substeps"] == 1


@pytest.mark.parametrize(
    "design,substeps",
    [("zoh", 1), ("ode", 1), ("ode", 33)],
)
def test_leg_lqr_matches_python_control(theory, design, substeps):
    """The leg at its default geometry, 30 Hz, default weights Q = diag(1, 1, 0, 0), R = I."""
    p = prediction(theory, "--scenario", "leg", "--law", "lqr",
                   "--design-model", design, "--design-substeps", str(substeps),
                   "--impulse", "0.1", "--seconds", "2")
    assert p["plant"] == "leg" and p["joints"] == 2
    ad, bd, e_ref = assert_model_and_gain(p, *mechanical_ab(*leg_mg()), design, substeps,
                                          np.diag([1.0, 1, 0, 0]), np.eye(2), f"leg {design}/{substeps}")
    e = np.array([complex(z["re"], z["im"]) for z in p["poles"]])
    assert np.allclose(np.sort_complex(e), np.sort_complex(np.asarray(e_ref)), rtol=1e-8, atol=1e-9)
    assert p["stable"]
    # One impulse value is a torque on the top link: joint forces [T, T].
    assert_impulse_response(p, ad, bd, [0.1, 0.1])


def test_leg_fixed_gain_is_stable_and_geometry_applies(theory):
    p = prediction(theory, "--scenario", "leg", "--law", "gains", "--seconds", "0.1")
    a, b = mechanical_ab(*leg_mg())
    ad, bd = scipy_zoh(a, b, H30)
    k = np.asarray(p["k"])
    assert k.shape == (2, 4)
    rho = max(abs(np.linalg.eigvals(ad - bd @ k)))
    assert abs(p["spectral_radius"] - rho) < 1e-10 and rho < 1
    # The fixed gain is the default lqr gain to two significant digits.
    k_lqr, _, _ = control.dlqr(ad, bd, np.diag([1.0, 1, 0, 0]), np.eye(2))
    np.testing.assert_array_equal(k, [[float(f"{v:.2g}") for v in row] for row in k_lqr])
    # A given geometry and gravity change the plant accordingly.
    geo = {"lower": {"length_m": 0.6, "mass_kg": 3.0, "width_m": 0.04},
           "upper": {"length_m": 0.4, "mass_kg": 10.0, "width_m": 0.08}}
    p = prediction(theory, "--scenario", "leg", "--leg-geometry", json.dumps(geo),
                   "--gravity", "9.0", "--seconds", "0.1")
    a, b = mechanical_ab(*leg_mg((0.6, 3.0, 0.04), (0.4, 10.0, 0.08), 9.0))
    np.testing.assert_allclose(p["a_c"], a, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(p["b_c"], b, rtol=1e-13, atol=1e-13)
