"""The documentation: every page's Python code runs, makes the figures its page shows and says
what its text claims; the API reference lists every public name; every page is in the nav.

The pages run through ``docs/hooks.py``'s ``run_page``, the function the site build uses, so the
tests and the build run the same code. References for the claims are closed forms (``-2 k_e``,
``+-sqrt(g)``, the Wilson interval), NumPy finite differences and SciPy rotations.
"""

from __future__ import annotations

import ast
import importlib.util
import pathlib
import re
import types

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import ambient
import ambient.experiments
import ambient.plot

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
_spec = importlib.util.spec_from_file_location("docs_hooks", DOCS / "hooks.py")
hooks = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(hooks)

PAGES = sorted(p for p in DOCS.rglob("*.md") if hooks.python_blocks(p.read_text()))
IMAGE = re.compile(r"!\[[^\]]*\]\(([^)\s]+\.png)\)")
ROLE = re.compile(r":(class|func|meth|mod|attr|data|exc|obj):`")


def _rel(page: pathlib.Path) -> str:
    return page.relative_to(DOCS).as_posix()


# --- what each page claims ---------------------------------------------------------------


def _getting_started(ns, out):
    # Fig. 1 starts at ||exp(2 pi/3 hat e2) - diag(-1, -1, 1)|| and ends near 0.
    R_init = Rotation.from_rotvec([0.0, 2 * np.pi / 3, 0.0]).as_matrix()
    want = np.linalg.norm(R_init - np.diag([-1.0, -1.0, 1.0]))
    err = ns["fig1"].metrics["err_R"]
    assert abs(err[0] - want) < 1e-12
    assert err[-1] < 1e-2 and ns["fig1"].metrics["drift"].max() < 1e-8
    assert ns["fig2"].metrics["err_R"][0] > 1.0 and ns["fig2"].metrics["err_R"][-1] < 1e-2


def _method(ns, out):
    text = "".join(out)
    # (linear:rigid): the six normal modes sit at -2 k_e, and at 0 without the term.
    for k_e in (0.0, 1.0, 2.5):
        line = next(ln for ln in text.splitlines() if ln.startswith(f"k_e = {k_e}: unc"))
        values = [float(v) for v in re.findall(r"-?\d+\.?\d*", line.split("[")[1])]
        np.testing.assert_allclose(values, np.full(6, -2 * k_e), atol=1e-8)
    assert "k_e = 0: The linear system is not stabilizable" in text
    # Off SO(3) the drift decays at 2 k_e (to first order).
    rates = re.findall(r"k_e = ([\d.]+): \|\|R\^T R - I\|\| decays at rate (-[\d.]+)", text)
    assert len(rates) == 3
    for k_e, rate in rates:
        assert abs(float(rate) + 2 * float(k_e)) < 0.03 * 2 * float(k_e)
    # The erratum, against NumPy central differences of V = 1/4 ||A^T A - I||^2.
    A = np.asarray(ns["A"])

    def V(M):
        return 0.25 * np.sum((M.T @ M - np.eye(3)) ** 2)

    h, fd = 1e-6, np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            E = np.zeros((3, 3))
            E[i, j] = h
            fd[i, j] = (V(A + E) - V(A - E)) / (2 * h)
    np.testing.assert_allclose(np.asarray(ns["grad"]), fd, atol=1e-8)
    np.testing.assert_allclose(A @ (A.T @ A - np.eye(3)), fd, atol=1e-8)  # the + sign
    assert np.abs(-A @ (A.T @ A - np.eye(3)) - fd).max() > 0.5  # the paper's - sign
    np.testing.assert_allclose(np.asarray(ns["library"]), fd, atol=1e-8)
    runs = ns["runs"]
    assert runs[1.0].metrics["drift"].max() * 10 < runs[0.0].metrics["drift"].max()


def _custom_manifold(ns, out):
    lin = ns["lin"]
    g = 9.81
    # Along TS^2: the inverted pendulum's +-sqrt(g), twice each.
    np.testing.assert_allclose(
        np.sort(lin.controllable_modes().real), [-(g**0.5)] * 2 + [g**0.5] * 2, atol=1e-9
    )
    # Normal to TS^2 with S = I: d(q3)/dt = v3 - 4 q3, d(v3)/dt = -v3, so -4 and -1.
    np.testing.assert_allclose(np.sort(lin.uncontrollable_modes().real), [-4.0, -1.0], atol=1e-9)
    assert "not stabilizable" in "".join(out)
    err = ns["traj"].metrics["err"]
    assert abs(err[0] - np.hypot(np.deg2rad(30.0), 0.5)) < 1e-12 and err[-1] < 1e-4
    drift = ns["off"].metrics["drift"]
    assert abs(drift[0] - np.hypot(1.1**2 - 1.0, 1.1 * 0.1)) < 1e-12  # (|q|^2 - 1, q . v)
    assert drift[-1] < 1e-2 * drift[0]
    assert float(np.abs(ns["ours"] - ns["theirs"]).max()) < 1e-12


def _rigid_body_design(ns, out):
    # With Q = diag(2 I_9, 8 I_3), R = I the rotational modes of (linear:rigid) close at
    # -(sqrt 3 -+ 1), each three times; the normal modes stay at -2 k_e = -2.
    closed = np.sort(ns["closed"])
    want = np.sort([-(3**0.5 + 1)] * 3 + [-2.0] * 6 + [-(3**0.5 - 1)] * 3)
    np.testing.assert_allclose(closed, want, atol=1e-8)
    angle = ns["angle"]
    assert abs(np.rad2deg(angle[0]) - 170.0) < 1e-9 and np.rad2deg(angle[-1]) < 0.01
    light, heavy = ns["tv_runs"][1.0], ns["tv_runs"][10.0]
    for run in (light, heavy):
        assert run.metrics["err_R"][-1] < 1e-2 * run.metrics["err_R"][0]
    # The page: the heavier weight on dR tracks faster, with larger inputs.
    assert heavy.metrics["err_R"][-1] < light.metrics["err_R"][-1]
    assert np.abs(heavy.us).max() > np.abs(light.us).max()
    # Remark 2: the gain at R_i is the gain at I moved by R -> R_i R.
    Ks = np.asarray(ns["schedule"].Ks)
    for R_i, K_i in zip(ns["points_R"], Ks, strict=True):
        T = np.block([[np.kron(R_i, np.eye(3)), np.zeros((9, 3))], [np.zeros((3, 9)), np.eye(3)]])
        np.testing.assert_allclose(K_i @ T, Ks[0], atol=1e-8)
    finals = [float(v) for v in re.findall(r"-> ([\d.e+-]+) rad", "".join(out))]
    assert len(finals) == 3 and max(finals) < 1e-3


def _monte_carlo(ns, out):
    result, report = ns["result"], ns["report"]
    assert report.n == 256 and 0 < report.n_converged < 256
    # Wilson score interval, by hand.
    n, p, z = report.n, report.n_converged / report.n, 1.959963984540054
    mid, half = p + z**2 / (2 * n), z * np.sqrt(p * (1 - p) / n + z**2 / (4 * n**2))
    np.testing.assert_allclose(
        report.interval, [(mid - half) / (1 + z**2 / n), (mid + half) / (1 + z**2 / n)], rtol=1e-9
    )
    # What the text says: the starts that have not converged lie near a half turn from R0.
    R0 = np.diag([-1.0, -1.0, 1.0])
    Rs = Rotation.from_matrix(result.x0[:, :9].reshape(-1, 3, 3))
    angle = (Rotation.from_matrix(R0).inv() * Rs).magnitude()
    assert np.all(angle[~result.converged] > np.deg2rad(150.0))
    assert ns["computed"] == [2, 3]  # the two chunks missing after the interruption
    np.testing.assert_array_equal(ns["resumed"].x_final, result.x_final)
    np.testing.assert_array_equal(ns["on_dask"].x_final, result.x_final)
    assert ns["mismatch"].report().n == 64


def _estimation(ns, out):
    text = "".join(out)
    # The error system's linearization: six normal modes at -2 k_e, three tangent at 0.
    eig = np.sort(np.linalg.eigvals(ns["design"].linearization.A).real)
    np.testing.assert_allclose(eig, [-2.0] * 6 + [0.0] * 3, atol=1e-9)
    assert np.all(ns["design"].poles.real < 0)
    Gamma = ns["Gamma"]
    assert np.abs(Gamma + Gamma.transpose(0, 2, 1)).max() < 1e-9 * np.abs(Gamma).max()
    assert "k_e = 0: NotStabilizableError" in text
    # One run: the ambient EKF close to the MEKF, the observer on SO(3) to 1e-6.
    rmse, drift = ns["rmse"], ns["drift"]
    assert rmse["ambient EKF"] < 1.25 * rmse["MEKF"] and rmse["MEKF"] < 3.0
    assert drift["ambient observer"] < 1e-6 and drift["MEKF"] < 1e-12


def _quadrotor(ns, out):
    text = "".join(out)
    np.testing.assert_allclose(ns["modes"], [-2.0] * 6, atol=1e-9)  # -2 k_e
    assert "k_e = 0: NotStabilizableError" in text
    settle, cases = ns["settle"], ns["cases"]
    # What the page says: case 1 the TV-LQR settles first, case 2 Lee's controller does.
    assert settle[(1, "ambient TV-LQR")] < settle[(1, "Lee")]
    assert settle[(2, "Lee")] < settle[(2, "ambient LQR at hover")]
    c2 = cases[2]
    assert abs(c2.lee.angle_R_deg[0] - 178.2) < 0.05 and c2.lee.err_R[0] < 0.05
    assert np.nanmax(c2.ambient.thrust) > 5 * np.nanmax(c2.lee.thrust)


CHECKS = {
    "index.md": _getting_started,
    "method.md": _method,
    "tutorials/custom-manifold.md": _custom_manifold,
    "tutorials/rigid-body-design.md": _rigid_body_design,
    "tutorials/monte-carlo.md": _monte_carlo,
    "tutorials/estimation.md": _estimation,
    "tutorials/quadrotor.md": _quadrotor,
}


@pytest.mark.slow  # every page's code; CI's mkdocs build runs it too
@pytest.mark.parametrize("page", PAGES, ids=_rel)
def test_page_code_runs_makes_its_figures_and_says_what_the_page_claims(page, tmp_path):
    ns, out = hooks.run_page(page, tmp_path)
    shown = set(IMAGE.findall(page.read_text()))
    made = {p.name for p in tmp_path.glob("*.png")}
    assert shown == made, f"the page shows {sorted(shown)}, its code makes {sorted(made)}"
    check = CHECKS.get(_rel(page))
    if check is not None:
        check(ns, out)


def test_pages_with_claims_still_have_code():
    assert set(CHECKS) <= {_rel(p) for p in PAGES}


def test_a_failing_block_names_the_page_and_block(tmp_path):
    page = tmp_path / "broken.md"
    page.write_text("```python\nx = 1\n```\n\ntext\n\n```python\nraise ValueError('no')\n```\n")
    with pytest.raises(hooks.ExampleError, match=r"broken.md: Python block 2 failed"):
        hooks.run_page(page, tmp_path)


# --- the API reference ---------------------------------------------------------------------


def _exported(module: types.ModuleType) -> set[str]:
    """Explicit re-exports (``from x import X as X``) and public top-level definitions."""
    tree = ast.parse(pathlib.Path(module.__file__).read_text())
    names: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.ImportFrom):
            names |= {a.name for a in node.names if a.asname == a.name}
        elif isinstance(node, ast.FunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            names |= {t.id for t in node.targets if isinstance(t, ast.Name)}
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return {n for n in names if not n.startswith("_")}


def _namespaces() -> dict[str, types.ModuleType]:
    out = {
        "ambient": ambient,
        "ambient.plot": ambient.plot,
        "ambient.experiments": ambient.experiments,
    }
    for name in _exported(ambient):
        obj = getattr(ambient, name)
        if isinstance(obj, types.ModuleType):
            out[f"ambient.{name}"] = obj
    return out


def _directives() -> dict[str, set[str]]:
    """``{api page: the objects its ::: lines document}``."""
    return {
        p.name: set(re.findall(r"^::: (\S+)", p.read_text(), flags=re.M))
        for p in (DOCS / "api").glob("*.md")
    }


def test_every_public_name_is_in_the_api_reference():
    namespaces = _namespaces()
    assert {
        "ambient.rigid_body",
        "ambient.spherical_pendulum",
        "ambient.so3",
        "ambient.sphere",
    } <= set(namespaces)
    want = set(namespaces)
    for ns_name, module in namespaces.items():
        for name in _exported(module):
            if not isinstance(getattr(module, name), types.ModuleType):
                want.add(f"{ns_name}.{name}")
    documented = set().union(*_directives().values())
    assert sorted(want - documented) == [], "exported but not in docs/api/*.md"
    assert sorted(documented - want) == [], "in docs/api/*.md but not exported"


def test_one_api_page_per_namespace():
    for ns_name in _namespaces():
        pages = [page for page, objs in _directives().items() if ns_name in objs]
        assert len(pages) == 1, f"{ns_name} is the page of {pages}"
        page = pages[0]
        others = {o for o in _directives()[page] if o != ns_name}
        assert all(o.rpartition(".")[0] == ns_name for o in others), page


def test_every_page_is_in_the_nav():
    nav = (ROOT / "mkdocs.yml").read_text()
    for page in DOCS.rglob("*.md"):
        assert f": {_rel(page)}\n" in nav, f"{_rel(page)} is not in mkdocs.yml's nav"


def test_readme_links_to_the_pages():
    readme = (ROOT / "README.md").read_text()
    links = set(re.findall(r"\]\((docs/[^)#\s]+)", readme))
    assert {"docs/index.md", "docs/method.md", "docs/api/ambient.md"} <= links
    assert all((ROOT / link).is_file() for link in links), links


def test_ci_builds_the_site_strictly_before_the_tests():
    lines = (ROOT / ".ci" / "run").read_text().splitlines()
    build = next(i for i, ln in enumerate(lines) if "mkdocs build --strict" in ln)
    install = next(i for i, ln in enumerate(lines) if 'pip install -q ".[test]"' in ln)
    assert install < build < len(lines) - 1 and lines[-1].startswith("python -m pytest")


def test_docstrings_use_one_cross_reference_style():
    # Sphinx roles (:class:`X`) do not render on the site: cross-references are written as
    # mkdocs-autorefs links, [``X``][ambient.X], which `mkdocs build --strict` checks.
    offenders = [
        f"{p.relative_to(ROOT)}:{i}"
        for p in sorted((ROOT / "ambient").rglob("*.py"))
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if ROLE.search(line)
    ]
    assert offenders == []
