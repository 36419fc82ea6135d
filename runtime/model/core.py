"""Load a generated model with a numeric backend: ``numpy``, ``casadi`` or compiled ``c``.

Every backend offers the same functions with the same slot layout; the tests check that they
agree.  The model is immutable; states, inputs and parameters are plain NumPy vectors.
"""

from __future__ import annotations

import ctypes
import importlib.util
import sys
import tempfile
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from slungload.derive.errors import UserError
from slungload.derive.spec import validate
from slungload.derive.toolchain import SCHEMA, serialized_functions_file, tool_versions
from slungload.derive.topology import Layout, make_layout
from slungload.locations import SHIPPED_MODELS as GENERATED  # noqa: F401 - re-exported
from slungload.locations import find_model
from slungload.model import cbuild, integrity

BACKENDS = ("numpy", "casadi", "c")
_warned: set[str] = set()


def model_name(name_or_path: str) -> str:
    """Generated folder name of a topology: ``star:5`` -> ``star5``; a file -> its spec name."""
    if name_or_path.startswith("star:"):
        return "star" + name_or_path[5:]
    if name_or_path.endswith(".toml"):
        from slungload.derive.spec import load_formation

        return load_formation(name_or_path).name
    return name_or_path


def _warn_once(key: str, message: str) -> None:
    if key not in _warned:
        _warned.add(key)
        print(f"slungload: {message}", file=sys.stderr)


@cache
def _module(name: str, root: Path, digest: str) -> ModuleType:
    """``model.py`` executed from the bytes that match ``digest`` (its hash in the lock)."""
    path = root / name / "model.py"
    code = compile(integrity.verified_bytes(path.parent, path.name, {"files": {path.name: digest}}),
                   str(path), "exec")
    spec = importlib.util.spec_from_file_location(f"slungload_generated_{name}", path)
    module = importlib.util.module_from_spec(spec)
    exec(code, module.__dict__)  # the checked bytes, never the file read again
    if getattr(module, "SCHEMA", None) != SCHEMA:
        raise UserError(f"generated with schema {getattr(module, 'SCHEMA', None)}, this "
                        f"slungload reads schema {SCHEMA}; regenerate with `slungload derive "
                        "--all`", str(path))
    return module


def _check_layout(layout: Layout, params: np.ndarray, module: ModuleType,
                  lock_path: Path) -> None:
    """The generated module's slots and defaults must be the ones of its lock file."""
    L = layout
    ours = (L.name, L.root, list(L.bodies), L.kinds, [list(j) for j in L.joints],
            list(L.state_names), list(L.input_names), list(L.param_names),
            list(L.quaternion_slots), params.tolist())
    theirs = (module.NAME, module.ROOT, list(module.BODIES), dict(module.KINDS),
              [list(j) for j in module.JOINTS], list(module.STATE_NAMES),
              list(module.INPUT_NAMES), list(module.PARAM_NAMES), list(module.QUATERNION_SLOTS),
              [float(v) for v in module.DEFAULT_PARAMS])
    if ours != theirs:
        raise UserError("model.py does not lay out the slots its lock file's spec gives; "
                        "regenerate with `slungload derive --all`", str(lock_path))


class Model:
    """A generated formation model bound to one backend.

    Parameters
    ----------
    name : str
        Generated model name (``two_quad``, ``three_quad``, ``star5`` or ``star:5``).
    backend : {"numpy", "casadi", "c"}
        ``c`` compiles the generated C on first use and falls back to ``casadi`` (saying so once)
        when no compiler is present.

    Attributes
    ----------
    layout : Layout
        Slot names and the joint tree, laid out from the spec in the model's lock file.
    default_params : numpy.ndarray
        Parameter values of the formation spec.
    """

    def __init__(self, name: str, backend: str = "numpy", root: Path | None = None):
        if backend not in BACKENDS:
            raise UserError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
        self.name = model_name(name)
        # No root: the shipped models, then the user's models folder, then ./generated.
        self.root = root = find_model(self.name) if root is None else root
        folder = root / self.name
        self._lock = lock = integrity.read_lock(folder)
        formation = validate(lock["spec"], str(self._lock_path))
        self.layout: Layout = make_layout(formation)
        integrity.check_consistent(lock, formation, self.layout, folder)
        integrity.check_files(folder, lock)  # every file, whichever backend reads which
        self.default_params = np.array(lock["default_params"], dtype=float)
        self._py_module: ModuleType | None = None
        if backend == "numpy":
            self._py  # noqa: B018  (load now, so that a broken model.py fails at load time)
        self._check_tools()
        self._impl: Any = None
        if backend == "c":
            try:
                self._impl = _CModel(self)
            except (FileNotFoundError, cbuild.CacheUnavailableError) as exc:
                _warn_once(type(exc).__name__, f"{exc}; using the casadi backend instead")
                backend = "casadi"
        if backend == "casadi":
            self._impl = _CasadiModel(self)
        self.backend = backend

    @property
    def _lock_path(self) -> Path:
        return self.root / self.name / "model.lock.json"

    @property
    def _py(self) -> ModuleType:
        """The generated NumPy module, loaded on first use (star8's takes about 1 s to compile).

        The casadi and c backends need it only for NumPy batches (``state.batch_kinematics``).
        """
        if self._py_module is None:
            module = _module(self.name, self.root, self._lock["files"].get("model.py", ""))
            _check_layout(self.layout, self.default_params, module, self._lock_path)
            self._py_module = module
        return self._py_module

    def _check_tools(self) -> None:
        installed = tool_versions()
        if self._lock["tools"] != installed:
            _warn_once("tools", f"{self.name} was generated with {self._lock['tools']}, installed "
                       f"are {installed}; `slungload derive --check` tells whether it matters")

    @property
    def spec(self) -> dict[str, Any]:
        """The canonical formation spec the model was generated from (from its lock file)."""
        return self._lock["spec"]

    def body_spec(self, body: str) -> dict[str, Any]:
        """One body's entry of :attr:`spec` (mass, inertia, arm, torque_ratio, ...)."""
        return next(b for b in self.spec["body"] if b["name"] == body)

    # --- parameters ---------------------------------------------------------------------------

    def param_vector(self, overrides: dict[str, float] | None = None) -> np.ndarray:
        """Default parameters with some slots replaced by name."""
        p = self.default_params.copy()
        for key, value in (overrides or {}).items():
            if key not in self.layout.param_names:
                raise UserError(f"unknown parameter {key!r}; parameters are "
                                f"{', '.join(self.layout.param_names)}")
            p[self.layout.param_names.index(key)] = float(value)
        return p

    def zero_input(self) -> np.ndarray:
        """An input vector of zeros."""
        return np.zeros(self.layout.nu)

    # --- model functions ----------------------------------------------------------------------

    def rhs(self, t: float, x: np.ndarray, u: np.ndarray, params: np.ndarray) -> np.ndarray:
        """State derivative ``f(t, x, u, params)`` (time-invariant; ``t`` is for integrators)."""
        if self._impl is None:
            return self._py.rhs(x, u, params)
        return self._impl.rhs(x, u, params)

    f = rhs

    def mass_matrix(self, x: np.ndarray, params: np.ndarray) -> np.ndarray:
        """Reduced mass matrix (nv x nv)."""
        if self._impl is None:
            return self._py.mass_matrix(x, params)
        return self._impl.call("mass_matrix", x, params)[0].reshape(self.layout.nv,
                                                                    self.layout.nv)

    def kinematics(self, x: np.ndarray, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions and velocities of every body's centre of mass, each (nb, 3)."""
        nb = len(self.layout.bodies)
        if self._impl is None:
            pos, vel = self._py.kinematics(x, params)
            return pos, vel
        pos, vel = self._impl.call("kinematics", x, params)
        return pos.reshape(nb, 3), vel.reshape(nb, 3)

    def positions(self, x: np.ndarray, params: np.ndarray) -> np.ndarray:
        """World CoM positions (nb, 3), file order."""
        return self.kinematics(x, params)[0]

    def velocities(self, x: np.ndarray, params: np.ndarray) -> np.ndarray:
        """World CoM velocities (nb, 3), file order."""
        return self.kinematics(x, params)[1]

    def energy(self, x: np.ndarray, params: np.ndarray) -> float:
        """Kinetic plus potential energy."""
        kin, pot = self.energy_parts(x, params)
        return float(kin + pot)

    def energy_parts(self, x: np.ndarray, params: np.ndarray) -> np.ndarray:
        """Kinetic and potential energy."""
        if self._impl is None:
            return self._py.energy(x, params)
        return self._impl.call("energy", x, params)[0]

    def joint_forces(self, x: np.ndarray, u: np.ndarray, params: np.ndarray) -> np.ndarray:
        """World force on each joint's child body (n_joints, 3), joints in file order."""
        if self._impl is None:
            return self._py.joint_forces(x, u, params)
        return self._impl.call("joint_forces", x, u, params)[0].reshape(-1, 3)

    def jacobians(self, x: np.ndarray, u: np.ndarray,
                  params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``d xdot/d x`` (nx, nx) and ``d xdot/d u`` (nx, nu) by automatic differentiation.

        The NumPy and C backends build them column by column from their generated forward-mode
        derivative ``rhs_jvp`` (the CasADi backend maps it over all unit directions in one call).
        """
        if self._impl is None:
            return self._py.rhs_D_x(x, u, params), self._py.rhs_D_u(x, u, params)
        return self._impl.jacobians(x, u, params)

    @property
    def compiled(self) -> bool:
        """Whether the model runs on compiled C (the ``c`` backend with a working compiler)."""
        return isinstance(self._impl, _CModel)

    def rk4(self, x: np.ndarray, u: np.ndarray, params: np.ndarray, dt: float,
            steps: int = 1) -> np.ndarray:
        """``steps`` fixed RK4 steps of ``dt`` with constant input, quaternions renormalised."""
        if self.compiled:
            return self._impl.rk4(x, u, params, dt, steps)
        from slungload.integrate import rk4_step

        for _ in range(steps):
            x = rk4_step(self, 0.0, x, u, params, dt)
        return x


def load_model(name: str, backend: str = "numpy", root: Path | None = None) -> Model:
    """Load the generated model ``name`` with ``backend`` (see :class:`Model`)."""
    return Model(name, backend, root)


class _CasadiModel:
    """The model's CasADi functions, deserialized from the file derive wrote next to its C."""

    def __init__(self, model: Model):
        self.model = model
        self.functions = casadi_functions(model)
        self._jacobian: Any = None  # built on first use

    def call(self, fname: str, *args: np.ndarray) -> list[np.ndarray]:
        out = self.functions[fname](*args)
        out = out if isinstance(out, tuple) else (out,)
        return [np.asarray(o, dtype=float).ravel(order="F") for o in out]

    def rhs(self, x: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
        return np.asarray(self.functions["rhs"](x, u, p), dtype=float).ravel()

    def jacobians(self, x: np.ndarray, u: np.ndarray, p: np.ndarray):
        """Every Jacobian column in one call of ``rhs_jvp`` mapped over the unit directions."""
        L = self.model.layout
        n = L.nx + L.nu
        if self._jacobian is None:
            self._jacobian = self.functions["rhs_jvp"].map(n)
            self._seeds = (np.eye(L.nx, n), np.eye(L.nu, n, L.nx))
        J = np.asarray(self._jacobian(np.tile(np.reshape(x, (-1, 1)), n),
                                      np.tile(np.reshape(u, (-1, 1)), n),
                                      np.tile(np.reshape(p, (-1, 1)), n), *self._seeds),
                       dtype=float)
        return J[:, :L.nx], J[:, L.nx:]


def casadi_functions(model: Model) -> dict[str, Any]:
    """The model's serialized CasADi functions, hash-checked, their sizes checked by the lock."""
    folder = model.root / model.name
    name = serialized_functions_file(model.name)
    functions = _casadi_functions(folder, model._lock["files"].get(name, ""))
    integrity.check_signatures({k: integrity.casadi_signature(f) for k, f in functions.items()},
                               model.layout, folder / name, model._lock)
    return functions


@cache
def _casadi_functions(folder: Path, digest: str) -> dict[str, Any]:
    import casadi as ca

    name = serialized_functions_file(folder.name)
    text = integrity.verified_bytes(folder, name, {"files": {name: digest}}).decode()
    functions = {}
    for line in text.splitlines():
        if line and not line.startswith("#"):  # the header says what generated the file
            fname, data = line.split(" ", 1)
            functions[fname] = ca.Function.deserialize(data)
    return functions


_DP = ctypes.c_void_p  # arrays are passed as raw addresses: data_as() costs microseconds


class _CModel:
    """The generated C, compiled into the cache and called through ctypes."""

    def __init__(self, model: Model):
        self.model = model
        folder = model.root / model.name
        n = model.name
        self.folder = folder
        self.lib = self._library("")
        self.aux: ctypes.CDLL | None = None  # compiled on first use
        L = model.layout
        self.sizes = {"x": L.nx, "u": L.nu, "p": L.np}
        nb, nj = len(L.bodies), len(L.joints)
        self.out_sizes = {"rhs": [L.nx], "mass_matrix": [L.nv * L.nv],
                          "kinematics": [3 * nb, 3 * nb], "energy": [2],
                          "joint_forces": [3 * nj]}
        self.fn = {k: getattr(self.lib, f"{n}_api_{k}") for k in ("rhs", "kinematics", "energy")}
        self.rhs_fn = self.fn["rhs"]
        self.rhs_fn.argtypes = [_DP] * 4
        self.buffers = tuple(np.empty(n) for n in (L.nx, L.nu, L.np, L.nx))
        self.addresses = tuple(b.ctypes.data for b in self.buffers)
        self.rk4_fn = getattr(self.lib, f"{n}_api_rk4")
        self.rk4_fn.argtypes = [_DP, _DP, _DP, ctypes.c_double, ctypes.c_int, _DP]

    @staticmethod
    def _ptr(a: np.ndarray) -> ctypes.c_void_p:
        return ctypes.c_void_p(a.ctypes.data)  # typed: a bare int would pass as a C int

    def _vec(self, a: np.ndarray, n: int, what: str) -> np.ndarray:
        a = np.ascontiguousarray(a, dtype=float)
        if a.shape != (n,):
            raise ValueError(f"{self.model.name}: {what} must have shape ({n},), got {a.shape}")
        return a

    def _aux(self, fname: str) -> Any:
        """A function of the auxiliary library (Jacobians, mass matrix, joint forces)."""
        if self.aux is None:
            self.aux = self._library("_aux")
        return getattr(self.aux, f"{self.model.name}_api_{fname}")

    def _library(self, part: str) -> ctypes.CDLL:
        """Compile (or find in the cache) the checked C of ``part`` and check its sizes."""
        m, n = self.model, self.model.name
        with tempfile.TemporaryDirectory(prefix="slungload-src-") as tmp:
            sources = integrity.stage_sources(self.folder, m._lock,
                                              [f"{n}_api{part}.c", f"{n}_casadi{part}.c"],
                                              Path(tmp))
            path = cbuild.build(sources, n + part)
        lib = cbuild.load_library(path)
        found = integrity.library_signatures(lib, n, part, integrity.PARTS[part])
        integrity.check_signatures(found, m.layout, path, m._lock)
        return lib

    def call(self, fname: str, *args: np.ndarray) -> list[np.ndarray]:
        if fname not in self.fn:
            self.fn[fname] = self._aux(fname)
        names = ("x", "u", "p") if len(args) == 3 else ("x", "p")
        ins = [self._vec(a, self.sizes[k], k) for a, k in zip(args, names, strict=True)]
        outs = [np.empty(n) for n in self.out_sizes[fname]]
        if self.fn[fname](*map(self._ptr, ins), *map(self._ptr, outs)):
            raise RuntimeError(f"{self.model.name}_api_{fname} failed")
        return outs

    def _load(self, x: np.ndarray, u: np.ndarray, p: np.ndarray) -> None:
        """Copy the arguments into the fixed buffers whose addresses are cached.

        Reading ``ndarray.ctypes.data`` costs more than the model itself, so the hot paths
        (rhs for solve_ivp, rk4 for the flight loop) pass cached addresses.
        """
        bx, bu, bp, _ = self.buffers
        try:
            bx[:], bu[:], bp[:] = x, u, p
        except ValueError:
            for a, k in ((x, "x"), (u, "u"), (p, "p")):
                self._vec(a, self.sizes[k], k)
            raise

    def rhs(self, x: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
        self._load(x, u, p)
        if self.rhs_fn(*self.addresses):
            raise RuntimeError(f"{self.model.name}_api_rhs failed")
        return self.buffers[3].copy()

    def rk4(self, x: np.ndarray, u: np.ndarray, p: np.ndarray, dt: float,
            steps: int) -> np.ndarray:
        self._load(x, u, p)
        ax, au, ap, aout = self.addresses
        if self.rk4_fn(ax, au, ap, dt, steps, aout):
            raise RuntimeError(f"{self.model.name}_api_rk4 failed")
        return self.buffers[3].copy()

    def jacobians(self, x: np.ndarray, u: np.ndarray, p: np.ndarray):
        L, n = self.model.layout, self.model.name
        x, u, p = (self._vec(a, self.sizes[k], k) for a, k in ((x, "x"), (u, "u"), (p, "p")))
        jx, ju = np.empty(L.nx * L.nx), np.empty(L.nx * L.nu)
        for fname, out in (("rhs_D_x", jx), ("rhs_D_u", ju)):
            if self._aux(fname)(*map(self._ptr, (x, u, p, out))):
                raise RuntimeError(f"{n}_api_{fname} failed")
        return jx.reshape(L.nx, L.nx, order="F"), ju.reshape(L.nx, L.nu, order="F")
