"""Runtime model loading: backend fallback, input checks, clear errors for bad names."""

import hashlib
import json

import numpy as np
import pytest

from slungload.derive.errors import UserError
from slungload.model import cbuild
from slungload.model import core as runtime_model
from slungload.model.core import load_model


def test_c_backend_falls_back_to_casadi_without_a_compiler(monkeypatch, capsys):
    monkeypatch.setattr(cbuild, "compiler", lambda: None)
    monkeypatch.setattr(runtime_model, "_warned", set())
    first = load_model("star1", "c")
    second = load_model("star1", "c")
    assert first.backend == second.backend == "casadi"
    err = capsys.readouterr().err
    assert err.count("no C compiler found") == 1  # said once, not per model
    x = np.zeros(first.layout.nx)
    x[list(first.layout.quaternion_slots)] = 1.0
    u = np.zeros(first.layout.nu)
    assert np.isfinite(first.rhs(0, x, u, first.default_params)).all()


@pytest.mark.needs_cc
def test_compiled_library_is_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("SLUNGLOAD_CACHE", str(tmp_path))
    m = load_model("star1", "numpy")
    folder = m.root / m.name
    sources = [folder / "star1_api.c", folder / "star1_casadi.c"]
    first = cbuild.build(sources, "star1")
    mtime = first.stat().st_mtime_ns
    assert cbuild.build(sources, "star1") == first and first.stat().st_mtime_ns == mtime
    # No temporary left behind: the library and its size/hash sidecar only.
    assert sorted(p.name for p in tmp_path.iterdir()) == [first.name, first.name + ".json"]


def test_unknown_model_and_parameter_are_user_errors():
    with pytest.raises(UserError, match="no generated model 'nope'"):
        load_model("nope")
    m = load_model("two_quad", "numpy")
    with pytest.raises(UserError, match="unknown parameter 'quad9.mass'"):
        m.param_vector({"quad9.mass": 1.0})
    with pytest.raises(UserError, match="unknown backend"):
        load_model("two_quad", "fortran")


@pytest.mark.parametrize("backend", ["numpy", pytest.param("c", marks=pytest.mark.needs_cc)])
def test_wrong_state_size_is_a_clear_error(backend):
    m = load_model("two_quad", backend)
    with pytest.raises(ValueError, match="41"):
        m.rhs(0, np.zeros(40), m.zero_input(), m.default_params)


def test_numpy_module_evaluates_batches(rng):
    from conftest import random_state

    m = load_model("three_quad", "numpy")
    xs = np.stack([random_state(m, rng) for _ in range(4)], axis=1)
    us = rng.normal(size=(m.layout.nu, 4))
    batch = m._py.rhs(xs, us, m.default_params[:, None])
    for k in range(4):
        assert np.allclose(batch[:, k], m.rhs(0, xs[:, k], us[:, k], m.default_params),
                           rtol=1e-14, atol=1e-14)


def test_edited_serialized_functions_are_refused(tmp_path):
    import shutil

    shutil.copytree(load_model("star1", "numpy").root / "star1", tmp_path / "star1")
    path = tmp_path / "star1" / "star1_casadi_functions.txt"
    path.write_text(path.read_text().replace("# Do NOT edit", "# Do not edit"))
    with pytest.raises(UserError, match="does not match its SHA-256 in model.lock.json"):
        load_model("star1", "casadi", root=tmp_path)


def test_model_py_that_disagrees_with_its_lock_is_refused(tmp_path):
    import shutil

    shutil.copytree(load_model("star1", "numpy").root / "star1", tmp_path / "star1")
    path = tmp_path / "star1" / "model.py"
    path.write_text(path.read_text().replace('ROOT = "load"', 'ROOT = "quad1"'))
    for backend in ("numpy", "casadi"):  # every backend checks every file
        with pytest.raises(UserError, match="model.py: does not match its SHA-256"):
            load_model("star1", backend, root=tmp_path)
    # With the lock's hash made to match, the slots are compared with the lock's spec.
    lock_path = tmp_path / "star1" / "model.lock.json"
    lock = json.loads(lock_path.read_text())
    lock["files"]["model.py"] = hashlib.sha256(path.read_bytes()).hexdigest()
    lock_path.write_text(json.dumps(lock))
    m = load_model("star1", "casadi", root=tmp_path)  # the casadi backend never runs model.py
    assert m.layout.root == "load"
    with pytest.raises(UserError, match="does not lay out the slots"):
        load_model("star1", "numpy", root=tmp_path)
