"""Newton-Euler equations of a tree of rigid bodies joined by spherical joints.

Stoneking's method (paper eq. 1-11) writes Newton's and Euler's equations per body with the
joint reaction forces as unknowns, adds the joint acceleration constraints, and eliminates the
forces.  Two eliminations of the same equations live here:

* :func:`tree_dynamics`, used by the generated code: the elimination done along the tree.  Each
  branch is condensed onto the joint it hangs from (leaves first), as a linear relation between
  the joint's acceleration and its reaction force; the root's 6x6 system is solved last and the
  accelerations are propagated back out.  Cost grows linearly with the number of bodies, and
  every small solve is done in the body's own frame, where a cable's 1e-7 kg m^2 spin inertia
  stays on its own axis instead of mixing with 1e-2 terms (see FACTS.md).
* :func:`kkt_blocks`, the paper's dense block form (eq. 5): A, R, M, U, tau, nu, G for any
  tree.  The tests solve it numerically to check :func:`tree_dynamics` against an independent
  formulation; the equations document prints it.

Conventions: world frame north-east-down (gravity +z), body frames forward-right-down,
quaternions (w, x, y, z) body to world, angular velocities in each body's own frame.  The joint
force f of an edge acts on the child (+f) and on the parent (-f), world frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from slungload.derive import algebra as al
from slungload.derive.topology import INERTIA_SLOTS, Layout


@dataclass
class BodyTerms:
    """Symbols and derived quantities of one body (all lists of backend scalars)."""

    name: str
    kind: str
    q: list[Any]
    w: list[Any]
    mass: Any
    inertia: list[list[Any]]
    points: dict[str, list[Any]]
    drag: list[Any] | None
    C: list[list[Any]] | None = None  # body to world
    position: list[Any] | None = None
    velocity: list[Any] | None = None
    force: list[Any] | None = None  # applied, world frame, at the centre of mass
    torque: list[Any] | None = None  # applied, body frame


@dataclass
class System:
    """Everything the equations need, built from the slot symbols of one backend."""

    layout: Layout
    be: Any
    x: list[Any]
    u: list[Any]
    p: list[Any]
    g: Any
    bodies: dict[str, BodyTerms]
    root_position: list[Any]
    root_velocity: list[Any]
    sliders: dict[int, SliderTerms] = field(default_factory=dict)


@dataclass
class SliderTerms:
    """An elastic joint (:class:`derive.topology.Slider`): stretch, rate, spring and axis.

    ``u`` is the outward axis in the cable's frame; ``E`` (world) and ``cvec`` (the Coriolis
    part of the joint acceleration, 2 C (w x u) s_dot) are filled in by the kinematics.
    """

    cable: str
    on_child: bool
    s: Any
    sdot: Any
    stiffness: Any
    damping: Any
    u: list[Any]
    E: list[Any] | None = None
    cvec: list[Any] | None = None


def build_system(be: Any, layout: Layout, x: list[Any] | None = None, u: list[Any] | None = None,
                 p: list[Any] | None = None) -> System:
    """Unpack state, input and parameter slots into per-body terms, then do the kinematics.

    Parameters
    ----------
    be : backend
        :class:`derive.algebra.SympyBackend`, :class:`~derive.algebra.CasadiBackend` or
        :class:`~derive.algebra.FloatBackend`.
    layout : Layout
        Slot layout of the topology.
    x, u, p : list, optional
        Slot values; symbols of the backend are made for those not given.
    """
    x = list(be.symbols(layout.state_names)) if x is None else list(x)
    u = list(be.symbols(layout.input_names)) if u is None else list(u)
    p = list(be.symbols(layout.param_names)) if p is None else list(p)
    xs = dict(zip(layout.state_names, x, strict=True))
    us = dict(zip(layout.input_names, u, strict=True))
    ps = dict(zip(layout.param_names, p, strict=True))
    bodies = {}
    for name in layout.bodies:
        kind = layout.kinds[name]
        inertia = [[0] * 3 for _ in range(3)]
        for (i, j), label in zip(INERTIA_SLOTS, ("Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz"),
                                 strict=True):
            inertia[i][j] = inertia[j][i] = ps[f"{name}.{label}"]
        if kind == "cable":
            half = ps[f"{name}.length"] / 2
            points = {"top": [0, 0, -half], "bottom": [0, 0, half]}
        else:
            points = {pt: [ps[f"{name}.{pt}.{c}"] for c in "xyz"] for pt in layout.attach[name]}
        drag = [ps[f"{name}.k{c}"] for c in "xyz"] if kind == "quadrotor" else None
        bodies[name] = BodyTerms(
            name, kind, [xs[f"{name}.q{c}"] for c in "wxyz"], [xs[f"{name}.w{c}"] for c in "xyz"],
            ps[f"{name}.mass"], inertia, points, drag)
    sliders = {}
    for sl in layout.sliders:
        stretch = xs[f"{sl.name}.s"]
        sliders[sl.joint] = SliderTerms(
            sl.cable, sl.on_child, stretch, xs[f"{sl.name}.sdot"],
            sl.factor * ps[f"{sl.cable}.stiffness"], sl.factor * ps[f"{sl.cable}.damping"],
            list(sl.axis))
        # The attach point slides outward along the axis: rho(s) = rho0 + u s.
        points = bodies[sl.cable].points
        points[sl.point] = al.add(points[sl.point], al.scale(stretch, list(sl.axis)))
    system = System(layout, be, x, u, p, ps["g"], bodies,
                    [xs[f"{layout.root}.{c}"] for c in "xyz"],
                    [xs[f"{layout.root}.v{c}"] for c in "xyz"], sliders)
    _kinematics(system)
    _applied_loads(system, us)
    return system


def _kinematics(s: System) -> None:
    """Rotation, centre-of-mass position and world velocity of every body, root outwards."""
    be = s.be
    for name in s.layout.tree_order():
        b = s.bodies[name]
        s2 = be.let(f"s.{name}", 2 / al.quat_norm2(b.q))
        b.C = be.let_mat(f"C.{name}.", al.quat_to_dcm(b.q, s2))
        edge = s.layout.parent_edge(name)
        if edge is None:
            b.position, b.velocity = s.root_position, s.root_velocity
            continue
        parent = s.bodies[edge.parent]
        rp, rc = parent.points[edge.parent_point], b.points[edge.child_point]
        # The joint point, reached from the parent and from the child, is the same point.
        b.position = be.let_vec(f"p.{name}.", al.sub(
            al.add(parent.position, al.matvec(parent.C, rp)), al.matvec(b.C, rc)))
        velocity = al.sub(
            al.add(parent.velocity, al.matvec(parent.C, al.cross(parent.w, rp))),
            al.matvec(b.C, al.cross(b.w, rc)))
        sl = s.sliders.get(edge.joint)
        if sl is not None:
            # The sliding point adds C u s_dot: the child moves away from the joint when the
            # slider is on it (-E s_dot), with the joint when it is on the parent (+E s_dot).
            cable = b if sl.on_child else parent
            sl.E = be.let_vec(f"E.{name}.", al.matvec(cable.C, sl.u))
            sl.cvec = be.let_vec(f"cv.{name}.", al.scale(
                2 * sl.sdot, al.matvec(cable.C, al.cross(cable.w, sl.u))))
            velocity = al.add(velocity, al.scale(-sl.sdot if sl.on_child else sl.sdot, sl.E))
        b.velocity = be.let_vec(f"v.{name}.", velocity)


def _applied_loads(s: System, us: dict[str, Any]) -> None:
    """Gravity, external forces, and for quadrotors thrust, torques and linear drag (eq. 13)."""
    for name, b in s.bodies.items():
        force = [us[f"{name}.f{c}"] for c in "xyz"]
        force[2] = force[2] + b.mass * s.g
        torque: list[Any] = [0, 0, 0]
        if b.kind == "quadrotor":
            thrust = us[f"{name}.thrust"]
            # Thrust acts along body -z; drag opposes the world velocity, K_t diagonal.
            force = [force[i] - b.C[i][2] * thrust - b.drag[i] * b.velocity[i] for i in range(3)]
            torque = [us[f"{name}.t{c}"] for c in "xyz"]
        b.force = s.be.let_vec(f"F.{name}.", force)
        b.torque = torque


# --- the elimination along the tree -------------------------------------------------------

@dataclass
class _Branch:
    """A branch condensed onto the joint it hangs from, in the world frame.

    The force its parent applies, f = K a_joint + k, and the body's angular acceleration,
    w_dot = P C^T a_joint + p_vec, in terms of the joint's world acceleration a_joint.
    """

    K: list[list[Any]]
    k: list[Any]
    P: list[list[Any]]
    p_vec: list[Any]


def _wxw(w: list[Any], r: list[Any]) -> list[Any]:
    """Centripetal term w x (w x r) (the paper's w^xx r)."""
    return al.cross(w, al.cross(w, r))


def tree_dynamics(s: System) -> tuple[list[Any], dict[int, list[Any]]]:
    """State derivative by elimination along the tree, and the joint reaction forces.

    Each body's condensation and each joint's back-substitution is a subroutine of the backend
    (:meth:`derive.algebra.CasadiBackend.subroutine`): CasADi emits it once per shape and calls
    it for every body of that shape, so a star of eight quadrotors runs the code of one
    cable-quadrotor branch eight times instead of eight copies of it.

    Returns
    -------
    xdot : list
        Derivative of the state, in slot order.
    joint_forces : dict
        Joint index (file order) to the world-frame force on the child body.
    """
    be, layout = s.be, s.layout
    branches: dict[str, _Branch] = {}
    # Branches behind an elastic joint, condensed through the slider onto the parent's side.
    condensed: dict[str, _Branch] = {}
    tension = {j: _tension(be, sl) for j, sl in s.sliders.items()}
    # Leaves first: each body's children are condensed before the body itself.
    for name in reversed(layout.tree_order()):
        b = s.bodies[name]
        edge = layout.parent_edge(name)
        rho = b.points[edge.child_point] if edge else [0, 0, 0]
        children = layout.child_edges(name)
        args = [*_flat(b.C), *b.w, b.mass, *_flat(b.inertia), *rho, *b.force, *b.torque]
        for child in children:
            c = condensed.get(child.child, branches[child.child])
            args += [*b.points[child.parent_point], *_flat(c.K), *c.k]
        n = len(children)
        if edge is None:
            out = be.subroutine(f"root{n}", lambda a, n=n, name=name: _condense(
                be, name, a, n, root=True), args)
            root = (out[:3], out[3:6])
            break
        out = be.subroutine(f"condense{n}", lambda a, n=n, name=name: _condense(
            be, name, a, n, root=False), args)
        branches[name] = _Branch(_mat(out[:9]), out[9:12], _mat(out[12:21]), out[21:24])
        sl = s.sliders.get(edge.joint)
        if sl is not None:
            br = branches[name]
            key = "slide_child" if sl.on_child else "slide_parent"
            out = be.subroutine(key, lambda a, name=name, sign=1 if sl.on_child else -1:
                                _slide(be, name, a, sign),
                                [*_flat(br.K), *br.k, *sl.E, *sl.cvec, tension[edge.joint]])
            condensed[name] = _Branch(_mat(out[:9]), out[9:12], br.P, br.p_vec)

    # Root outwards: accelerations of every body, and the joint forces.
    s_root, wdot_root = root
    acc = {layout.root: be.let_vec("a_root.", al.matvec(s.bodies[layout.root].C, s_root))}
    wdot = {layout.root: wdot_root}
    forces: dict[int, list[Any]] = {}
    stretch_acc: dict[int, Any] = {}
    for edge in layout.edges:
        parent, child = s.bodies[edge.parent], s.bodies[edge.child]
        br = branches[edge.child]
        args = [*acc[edge.parent], *_flat(parent.C), *wdot[edge.parent], *parent.w,
                *parent.points[edge.parent_point], *_flat(child.C), *child.w,
                *child.points[edge.child_point], *_flat(br.P), *br.p_vec, *_flat(br.K), *br.k]
        sl = s.sliders.get(edge.joint)
        if sl is None:
            out = be.subroutine("propagate", lambda a, name=edge.child: _propagate(be, name, a),
                                args)
        else:
            key = "propagate_child" if sl.on_child else "propagate_parent"
            out = be.subroutine(key, lambda a, name=edge.child, on=sl.on_child:
                                _propagate_slider(be, name, a, on),
                                [*args, *sl.E, *sl.cvec, tension[edge.joint]])
            stretch_acc[edge.joint] = out[9]
        wdot[edge.child], acc[edge.child], forces[edge.joint] = out[:3], out[3:6], out[6:9]

    xdot = list(s.root_velocity)
    for name in layout.bodies:
        b = s.bodies[name]
        xdot += al.quat_rate(b.q, b.w)
    xdot += acc[layout.root]
    for name in layout.bodies:
        xdot += wdot[name]
    xdot += [s.sliders[sl.joint].sdot for sl in layout.sliders]
    xdot += [stretch_acc[sl.joint] for sl in layout.sliders]
    return xdot, forces


def _tension(be: Any, sl: SliderTerms) -> Any:
    """Tension-only spring-damper: T = max(0, k s + c s_dot) while stretched (s > 0), else 0."""
    return be.let(f"T.{sl.cable}.{'c' if sl.on_child else 'p'}", be.step(sl.s) * be.ramp(
        sl.stiffness * sl.s + sl.damping * sl.sdot))


def _slide(be: Any, name: str, a: list[Any], sign: int) -> list[Any]:
    """Condense a branch through an elastic joint: eliminate the stretch acceleration.

    ``a`` packs the branch K (9), k, the slider axis E (world), cvec and the tension T.  With
    the joint acceleration a_j = a_m + E s_ddot + cvec and the branch on the child's side,
    ``sign`` = +1 (slider on the child: f = K a_m + k, E^T f = T, result in a_j) or -1
    (slider on the parent: f = K a_j + k, E^T f = -T, result in the parent's material a_m).
    Either way f = Kt a + kt with Kt = K - K E E^T K / D, D = E^T K E, and
    kt = (1 - K E E^T / D)(k - sign K cvec) + sign K E T / D.
    """
    K, k, E, cvec, T = _mat(a[0:9]), a[9:12], a[12:15], a[15:18], a[18]
    KE = be.let_vec(f"KE.{name}.", al.matvec(K, E))
    dinv = be.let(f"Dinv.{name}", 1 / al.dot(E, KE))
    Kt = [[K[i][j] - KE[i] * KE[j] * dinv for j in range(3)] for i in range(3)]
    kk = al.sub(k, al.scale(sign, al.matvec(K, cvec)))
    along = be.let(f"kE.{name}", (al.dot(E, kk) - sign * T) * dinv)
    kt = al.sub(kk, al.scale(along, KE))
    return [*_flat(be.let_mat(f"Kt.{name}.", Kt)), *be.let_vec(f"kt.{name}.", kt)]


def _propagate_slider(be: Any, name: str, a: list[Any], on_child: bool) -> list[Any]:
    """:func:`_propagate` through an elastic joint; also returns the stretch acceleration.

    ``a`` is :func:`_propagate`'s arguments, then E (world), cvec and the tension T.  The
    parent's material attach point moves with a_p; the child's with a_c.  Slider on the child:
    a_j = a_p, s_ddot = (E^T (K (a_j - cvec) + k) - T) / D, a_c = a_j - E s_ddot - cvec.  On the
    parent: s_ddot = (-T - E^T (K (a_p + cvec) + k)) / D, a_c = a_j = a_p + E s_ddot + cvec.
    """
    acc_p, C_p, wdot_p, w_p, rp = a[0:3], _mat(a[3:12]), a[12:15], a[15:18], a[18:21]
    C_c, w_c, rc = _mat(a[21:30]), a[30:33], a[33:36]
    P, p_vec, K, k = _mat(a[36:45]), a[45:48], _mat(a[48:57]), a[57:60]
    E, cvec, T = a[60:63], a[63:66], a[66]
    a_p = be.let_vec(f"aj.{name}.", al.add(acc_p, al.matvec(C_p, al.add(
        al.cross(wdot_p, rp), _wxw(w_p, rp)))))
    KE = be.let_vec(f"KE.{name}.", al.matvec(K, E))
    dinv = be.let(f"Dinv.{name}", 1 / al.dot(E, KE))
    if on_child:
        sdd = be.let(f"sdd.{name}", (al.dot(E, al.add(al.matvec(K, al.sub(a_p, cvec)), k))
                                     - T) * dinv)
        a_c = be.let_vec(f"am.{name}.", al.sub(al.sub(a_p, al.scale(sdd, E)), cvec))
    else:
        sdd = be.let(f"sdd.{name}", -(T + al.dot(E, al.add(al.matvec(K, al.add(a_p, cvec)),
                                                             k))) * dinv)
        a_c = be.let_vec(f"am.{name}.", al.add(al.add(a_p, al.scale(sdd, E)), cvec))
    sc = al.matvec(al.transpose(C_c), a_c)
    wdot = be.let_vec(f"wdot.{name}.", al.add(al.matvec(P, sc), p_vec))
    acc = be.let_vec(f"a.{name}.", al.sub(a_c, al.matvec(C_c, al.add(
        al.cross(wdot, rc), _wxw(w_c, rc)))))
    force = al.add(al.matvec(K, a_c), k)
    return [*wdot, *acc, *force, sdd]


def _flat(m: list[list[Any]]) -> list[Any]:
    return [e for row in m for e in row]


def _mat(v: list[Any]) -> list[list[Any]]:
    return [list(v[0:3]), list(v[3:6]), list(v[6:9])]


def _condense(be: Any, name: str, a: list[Any], n_children: int, root: bool) -> list[Any]:
    """Condense one body and its already condensed children onto the joint it hangs from.

    ``a`` packs C (9), w, mass, inertia (9), rho (the parent joint, body frame), the applied
    force (world) and torque (body), then per child its attach point and K (9), k.  Returns
    K, k (world) and P, p_vec of :class:`_Branch`, or for the root the root's body-frame
    acceleration and angular acceleration.
    """
    C, w, mass, inertia = _mat(a[0:9]), a[9:12], a[12], _mat(a[13:22])
    rho, force, torque = a[22:25], a[25:28], a[28:31]
    Ct = al.transpose(C)
    # Body-frame totals: Newton f_parent = Ks s + Kw wdot + f0, Euler H wdot = -Kw^T s + h.
    Ks = al.mscale(mass, al.eye(3))
    Kw = al.mscale(mass, al.skew(rho))
    f0 = al.sub(al.scale(-mass, _wxw(w, rho)), al.matvec(Ct, force))
    H = al.msub(inertia, al.mscale(mass, al.matmul(al.skew(rho), al.skew(rho))))
    h = al.sub(torque, al.cross(w, al.matvec(inertia, w)))
    h = al.add(h, al.cross(rho, f0))
    for i in range(n_children):
        o = 31 + 15 * i
        rc, cK, ck = a[o:o + 3], _mat(a[o + 3:o + 12]), a[o + 12:o + 15]
        d = al.sub(rc, rho)  # from this body's parent joint to the child's joint
        Kc = be.let_mat(f"Kb.{name}.{i}.", al.matmul(Ct, al.matmul(cK, C)))
        # Child joint acceleration (body frame) = s - d x wdot + w x (w x d).
        ec = al.add(al.matvec(Kc, _wxw(w, d)), al.matvec(Ct, ck))
        Kcd = al.matmul(Kc, al.skew(d))
        Ks = al.madd(Ks, Kc)
        Kw = al.msub(Kw, Kcd)
        f0 = al.add(f0, ec)
        H = al.msub(H, al.matmul(al.skew(d), Kcd))
        # Euler gains rho x ec through f_parent and loses rc x ec: net -d x ec.
        h = al.sub(h, al.cross(d, ec))
    Ks, Kw = be.let_mat(f"Ks.{name}.", Ks), be.let_mat(f"Kw.{name}.", Kw)
    f0, H, h = be.let_vec(f"f0.{name}.", f0), be.let_mat(f"H.{name}.", H), be.let_vec(
        f"h.{name}.", h)
    if root:
        s_root, wdot_root = _solve_root(be, name, Ks, Kw, f0, H, h)
        return [*s_root, *wdot_root]
    # H wdot = -Kw^T s + h  =>  wdot = P s + p_vec;  f = (Ks + Kw P) s + (Kw p_vec + f0).
    # The columns of -Kw^T are the rows of -Kw.
    cols = al.ldl_solve(be, f"H.{name}", H, [al.scale(-1, row) for row in Kw] + [h])
    P = al.transpose(cols[:3])
    p_vec = cols[3]
    K_body = al.madd(Ks, al.matmul(Kw, P))
    k_body = al.add(al.matvec(Kw, p_vec), f0)
    K_world = be.let_mat(f"K.{name}.", al.matmul(C, al.matmul(K_body, Ct)))
    k_world = be.let_vec(f"k.{name}.", al.matvec(C, k_body))
    return [*_flat(K_world), *k_world, *_flat(P), *p_vec]


def _propagate(be: Any, name: str, a: list[Any]) -> list[Any]:
    """Back-substitute one joint: the child's angular and linear acceleration, the joint force.

    ``a`` packs the parent's acceleration, C, w_dot, w and attach point, then the child's C,
    w and attach point, and the child's branch P, p_vec, K, k.
    """
    acc_p, C_p, wdot_p, w_p, rp = a[0:3], _mat(a[3:12]), a[12:15], a[15:18], a[18:21]
    C_c, w_c, rc = _mat(a[21:30]), a[30:33], a[33:36]
    P, p_vec, K, k = _mat(a[36:45]), a[45:48], _mat(a[48:57]), a[57:60]
    a_joint = be.let_vec(f"aj.{name}.", al.add(acc_p, al.matvec(C_p, al.add(
        al.cross(wdot_p, rp), _wxw(w_p, rp)))))
    sc = al.matvec(al.transpose(C_c), a_joint)
    wdot = be.let_vec(f"wdot.{name}.", al.add(al.matvec(P, sc), p_vec))
    acc = be.let_vec(f"a.{name}.", al.sub(a_joint, al.matvec(C_c, al.add(
        al.cross(wdot, rc), _wxw(w_c, rc)))))
    force = al.add(al.matvec(K, a_joint), k)
    return [*wdot, *acc, *force]


def _solve_root(be: Any, name: str, Ks: Any, Kw: Any, f0: Any, H: Any, h: Any):
    """Root: no parent force, so [[Ks, Kw], [Kw^T, H]] [s; wdot] = [-f0; h] (symmetric PD)."""
    KwT = al.transpose(Kw)
    big = [Ks[i] + Kw[i] for i in range(3)] + [KwT[i] + H[i] for i in range(3)]
    rhs = [-f for f in f0] + list(h)
    (sol,) = al.ldl_solve(be, f"root.{name}", big, [rhs])
    return sol[:3], sol[3:]  # s is the root's acceleration in its own frame


# --- quantities for checks and outputs ------------------------------------------------------

def velocity_jacobians(s: System) -> dict[str, list[list[Any]]]:
    """D v_b / d nu for every body.

    nu = (root velocity, all body rates in file order, then every slider's stretch rate).
    """
    layout = s.layout
    nv = layout.nv
    col = {name: 3 + 3 * i for i, name in enumerate(layout.bodies)}
    stretch_col = {sl.joint: 3 + 3 * len(layout.bodies) + i
                   for i, sl in enumerate(layout.sliders)}
    jac: dict[str, list[list[Any]]] = {}
    root = [[0] * nv for _ in range(3)]
    for i in range(3):
        root[i][i] = 1
    jac[layout.root] = root
    for edge in layout.edges:
        parent, child = s.bodies[edge.parent], s.bodies[edge.child]
        rp, rc = parent.points[edge.parent_point], child.points[edge.child_point]
        rows = [list(r) for r in jac[edge.parent]]
        # v_c = v_p - C_p rp^x w_p + C_c rc^x w_c
        a = al.matmul(parent.C, al.skew(rp))
        b = al.matmul(child.C, al.skew(rc))
        for i in range(3):
            for j in range(3):
                rows[i][col[edge.parent] + j] = rows[i][col[edge.parent] + j] - a[i][j]
                rows[i][col[edge.child] + j] = rows[i][col[edge.child] + j] + b[i][j]
        sl = s.sliders.get(edge.joint)
        if sl is not None:  # v_c gains -E s_dot (slider on the child) or +E s_dot
            c = stretch_col[edge.joint]
            for i in range(3):
                rows[i][c] = rows[i][c] + (-sl.E[i] if sl.on_child else sl.E[i])
        jac[edge.child] = rows
    return jac


def mass_matrix(s: System) -> list[list[Any]]:
    """Reduced mass matrix sum_b m_b J_b^T J_b + H_b^T I_b H_b in nu = (v_root, w_1, ..., w_nb).

    This is A + beta R^T of eq. 11 written in the tree's own coordinates.
    """
    layout = s.layout
    nv = layout.nv
    jac = velocity_jacobians(s)
    m = [[0] * nv for _ in range(nv)]
    for k, name in enumerate(layout.bodies):
        b = s.bodies[name]
        J = jac[name]
        for i in range(nv):
            for j in range(i, nv):
                term = J[0][i] * J[0][j] + J[1][i] * J[1][j] + J[2][i] * J[2][j]
                if not _is_zero(term):
                    m[i][j] = m[i][j] + b.mass * term
        o = 3 + 3 * k
        for i in range(3):
            for j in range(3):
                if j >= i:
                    m[o + i][o + j] = m[o + i][o + j] + b.inertia[i][j]
    for i in range(nv):
        for j in range(i):
            m[i][j] = m[j][i]
    return m


def _is_zero(e: Any) -> bool:
    try:
        return bool(e == 0)
    except Exception:  # noqa: BLE001 - CasADi raises for symbolic comparisons
        return False


def energy(s: System) -> tuple[Any, Any]:
    """Kinetic and potential energy (NED: potential -sum m g z), for conservation checks."""
    kinetic, potential = 0, 0
    for b in s.bodies.values():
        kinetic = kinetic + b.mass * al.dot(b.velocity, b.velocity) / 2
        kinetic = kinetic + al.dot(b.w, al.matvec(b.inertia, b.w)) / 2
        potential = potential - b.mass * s.g * b.position[2]
    for sl in s.sliders.values():  # the springs store energy only while stretched
        stretched = s.be.ramp(sl.s)
        potential = potential + sl.stiffness * stretched * stretched / 2
    return kinetic, potential


def kkt_blocks(s: System) -> dict[str, list[list[Any]]]:
    """The paper's eq. 5 blocks for any tree, as nested lists of scalars.

    Unknowns: x = (w_dot of every body in file order, root translational acceleration),
    y = (translational acceleration of every other body, file order), f = (joint forces, in
    tree edge order, each acting on the child).  Rows of A x + R f = tau are the Euler equations
    (body frame) and the root's Newton equation; M y + U f = nu the other Newton equations;
    R^T x + U^T y = G the joint acceleration constraints.
    """
    layout = s.layout
    if layout.sliders:
        raise NotImplementedError("the eq. 5 blocks are for spherical joints; elastic "
                                  "(sliding) joints are not in them")
    nb, ne = len(layout.bodies), len(layout.edges)
    others = [b for b in layout.bodies if b != layout.root]
    nx, ny, nf = 3 * nb + 3, 3 * len(others), 3 * ne
    A = [[0] * nx for _ in range(nx)]
    R = [[0] * nf for _ in range(nx)]
    M = [[0] * ny for _ in range(ny)]
    U = [[0] * nf for _ in range(ny)]
    tau, nu, G = [0] * nx, [0] * ny, [0] * nf
    rot = {n: 3 * i for i, n in enumerate(layout.bodies)}
    trans = {n: 3 * i for i, n in enumerate(others)}
    for name, b in s.bodies.items():
        o = rot[name]
        rhs = al.sub(b.torque, al.cross(b.w, al.matvec(b.inertia, b.w)))
        for i in range(3):
            tau[o + i] = rhs[i]
            for j in range(3):
                A[o + i][o + j] = b.inertia[i][j]
        if name == layout.root:
            for i in range(3):
                A[3 * nb + i][3 * nb + i] = b.mass
                tau[3 * nb + i] = b.force[i]
        else:
            for i in range(3):
                M[trans[name] + i][trans[name] + i] = b.mass
                nu[trans[name] + i] = b.force[i]
    for k, edge in enumerate(layout.edges):
        for body, point, sign in ((edge.child, edge.child_point, 1),
                                  (edge.parent, edge.parent_point, -1)):
            b = s.bodies[body]
            # Euler: J w_dot - sign r^x C^T f = ...;  Newton: m a - sign f = ...
            block = al.mscale(-sign, al.matmul(al.skew(b.points[point]), al.transpose(b.C)))
            for i in range(3):
                for j in range(3):
                    R[rot[body] + i][3 * k + j] = block[i][j]
                if body == layout.root:
                    R[3 * nb + i][3 * k + i] = -sign
                else:
                    U[trans[body] + i][3 * k + i] = -sign
        child, parent = s.bodies[edge.child], s.bodies[edge.parent]
        g_vec = al.sub(al.matvec(child.C, _wxw(child.w, child.points[edge.child_point])),
                       al.matvec(parent.C, _wxw(parent.w, parent.points[edge.parent_point])))
        for i in range(3):
            G[3 * k + i] = g_vec[i]
    return {"A": A, "R": R, "M": M, "U": U, "tau": [tau], "nu": [nu], "G": [G]}
