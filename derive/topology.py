"""The formation as a rooted tree, and the slot layout of state, input and parameter vectors.

The one :class:`Layout`: derive builds it to generate code, and the runtime builds it from a
generated model's lock file (this module is plain Python: no SymPy, CasADi or Jinja2).

The root is the load (every formation has exactly one, and in the paper's chain and stars it is
the centre of the tree, so paths to the leaves are shortest).  Bodies keep the file order in
every vector; the tree order (parents before children) is used only inside the derivation.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from slungload.derive.spec import Formation

INERTIA_NAMES = ("Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz")
INERTIA_SLOTS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


@dataclass(frozen=True)
class Edge:
    """A joint seen from the tree: ``child`` hangs from ``parent``.

    ``parent_point`` is the attach point on the parent, ``child_point`` the one on the child.
    ``joint`` is the index of the joint in the file.
    """

    joint: int
    parent: str
    parent_point: str
    child: str
    child_point: str


@dataclass(frozen=True)
class Slider:
    """A joint's attach point that slides along an elastic cable's axis (a stretch coordinate).

    ``cable.point`` is the attach point that slides, outward along the cable's own axis, against
    a tension-only spring-damper; ``on_child`` says whether the cable is the edge's child (else
    its parent).  The spring's stiffness and damping are ``factor`` times the cable body's
    ``stiffness`` and ``damping`` parameters: a chain of n links has n + 1 springs in series,
    each (n + 1) k for a cable of stiffness k, while each link's parameter is n k.
    """

    joint: int
    cable: str
    point: str
    on_child: bool
    factor: float

    @property
    def name(self) -> str:
        """Slot prefix, ``<cable>.<point>``."""
        return f"{self.cable}.{self.point}"

    @property
    def axis(self) -> tuple[int, int, int]:
        """Outward unit axis toward the joint in the cable's frame (top is -z, bottom +z)."""
        return (0, 0, -1) if self.point == "top" else (0, 0, 1)


@dataclass(frozen=True)
class Layout:
    """Names and order of everything a generated model takes and returns.

    Attributes
    ----------
    name : str
        Topology name (C symbol prefix).
    bodies : tuple of str
        Bodies in file order; every per-body block of every vector follows it.
    kinds : dict
        Body name to kind.
    root : str
        The root body (the load): its position and velocity are states.
    edges : tuple of Edge
        Joints in tree order: a parent's edge comes before its children's.
    attach : dict
        Body name to its attach point names.
    joints : tuple of (str, str)
        Joints in file order as ``("body.point", "body.point")`` pairs, as written in the file.
    state_names, input_names, param_names : tuple of str
        Slot names; see :func:`make_layout`.
    sliders : tuple of Slider
        Elastic joints in tree edge order; empty for a formation of rigid cables.
    """

    name: str
    bodies: tuple[str, ...]
    kinds: dict[str, str]
    root: str
    edges: tuple[Edge, ...]
    attach: dict[str, tuple[str, ...]]
    joints: tuple[tuple[str, str], ...]
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    param_names: tuple[str, ...]
    sliders: tuple[Slider, ...] = ()

    def slider(self, joint: int) -> Slider | None:
        """The slider of joint ``joint`` (file order), or None for a rigid joint."""
        return next((s for s in self.sliders if s.joint == joint), None)

    @property
    def quadrotors(self) -> tuple[str, ...]:
        """Quadrotor names in file order."""
        return tuple(b for b in self.bodies if self.kinds[b] == "quadrotor")

    @property
    def nx(self) -> int:
        """Length of the state vector: 3 + 4 nb + 3 + 3 nb."""
        return len(self.state_names)

    @property
    def nu(self) -> int:
        """Length of the input vector: 4 per quadrotor plus 3 per body."""
        return len(self.input_names)

    @property
    def np(self) -> int:
        """Length of the parameter vector."""
        return len(self.param_names)

    @property
    def nv(self) -> int:
        """Number of velocity coordinates (degrees of freedom): 3 + 3 nb + one per slider."""
        return 3 + 3 * len(self.bodies) + len(self.sliders)

    def tree_order(self) -> tuple[str, ...]:
        """Bodies with every parent before its children, root first."""
        return (self.root,) + tuple(e.child for e in self.edges)

    def parent_edge(self, body: str) -> Edge | None:
        """The edge by which ``body`` hangs from its parent (None for the root)."""
        return next((e for e in self.edges if e.child == body), None)

    def child_edges(self, body: str) -> tuple[Edge, ...]:
        """Edges to the children of ``body``, in tree order."""
        return tuple(e for e in self.edges if e.parent == body)

    @property
    def quaternion_slots(self) -> tuple[int, ...]:
        """Index of each body's ``qw`` in the state vector, file order."""
        return tuple(3 + 4 * i for i in range(len(self.bodies)))

    def state_index(self, name: str) -> int:
        """Slot of a state name such as ``load.vx``."""
        return self.state_names.index(name)

    def input_index(self, name: str) -> int:
        """Slot of an input name such as ``quad1.thrust``."""
        return self.input_names.index(name)


def make_layout(formation: Formation) -> Layout:
    """Orient the joint graph from the load and name every slot.

    State: root position (3), every body's quaternion ``qw, qx, qy, qz`` (body to world), root
    velocity (3, world), every body's angular velocity ``wx, wy, wz`` (its own frame).
    Input: per quadrotor ``thrust`` (N, along body -z) and body torques ``tx, ty, tz`` (N m),
    then per body an external world-frame force ``fx, fy, fz`` at its centre of mass.
    Parameters: ``g``, then per body its mass and inertia, its attach points (cables: length,
    elastic cables then ``stiffness`` and ``damping``) and, for quadrotors, the drag
    coefficients ``kx, ky, kz``.
    Elastic joints (:class:`Slider`) append to the state every stretch ``<cable>.<point>.s``
    [m], then every stretch rate ``<cable>.<point>.sdot`` [m/s], so rigid offsets stay valid.
    """
    bodies = tuple(b.name for b in formation.bodies)
    kinds = {b.name: b.kind for b in formation.bodies}
    root = next(b for b in bodies if kinds[b] == "load")
    neighbours: dict[str, list[tuple[int, str, str, str]]] = {b: [] for b in bodies}
    for i, j in enumerate(formation.joints):
        neighbours[j.a_body].append((i, j.a_point, j.b_body, j.b_point))
        neighbours[j.b_body].append((i, j.b_point, j.a_body, j.a_point))
    edges: list[Edge] = []
    seen = {root}
    queue = deque([root])
    while queue:
        body = queue.popleft()
        for joint, point, other, other_point in sorted(neighbours[body]):
            if other not in seen:
                seen.add(other)
                edges.append(Edge(joint, body, point, other, other_point))
                queue.append(other)

    state = [f"{root}.{c}" for c in "xyz"]
    state += [f"{b}.q{c}" for b in bodies for c in "wxyz"]
    state += [f"{root}.v{c}" for c in "xyz"]
    state += [f"{b}.w{c}" for b in bodies for c in "xyz"]
    inputs = [f"{q}.{c}" for q in bodies if kinds[q] == "quadrotor"
              for c in ("thrust", "tx", "ty", "tz")]
    inputs += [f"{b}.f{c}" for b in bodies for c in "xyz"]
    attach = {b.name: tuple(k for k, _ in b.attach) for b in formation.bodies}
    params = ["g"]
    for b in formation.bodies:
        params += [f"{b.name}.mass"] + [f"{b.name}.{n}" for n in INERTIA_NAMES]
        if b.kind == "cable":
            params.append(f"{b.name}.length")
            if b.elastic:
                params += [f"{b.name}.stiffness", f"{b.name}.damping"]
        else:
            params += [f"{b.name}.{p}.{c}" for p in attach[b.name] for c in "xyz"]
        if b.kind == "quadrotor":
            params += [f"{b.name}.k{c}" for c in "xyz"]
    sliders = _sliders(formation, edges)
    state += [f"{s.name}.s" for s in sliders] + [f"{s.name}.sdot" for s in sliders]
    joints = tuple((f"{j.a_body}.{j.a_point}", f"{j.b_body}.{j.b_point}")
                   for j in formation.joints)
    return Layout(formation.name, bodies, kinds, root, tuple(edges), attach, joints,
                  tuple(state), tuple(inputs), tuple(params), sliders)


def _sliders(formation: Formation, edges: list[Edge]) -> tuple[Slider, ...]:
    """One slider per joint that touches an elastic cable.

    It sits on the child if that is an elastic cable, else on the parent: two sliders at one
    joint would have no mass between them.
    """
    elastic = {b.name for b in formation.bodies if b.elastic}
    links = {b: len(chain) for _, chain in formation.segments for b in chain}
    out = []
    for e in edges:
        if e.child in elastic:
            cable, point, on_child = e.child, e.child_point, True
        elif e.parent in elastic:
            cable, point, on_child = e.parent, e.parent_point, False
        else:
            continue
        n = links.get(cable, 1)
        out.append(Slider(e.joint, cable, point, on_child, (n + 1) / n))
    return tuple(out)


def default_params(formation: Formation) -> list[float]:
    """Parameter values of the spec, in the order of :func:`make_layout`'s ``param_names``."""
    values = [formation.g]
    for b in formation.bodies:
        values.append(b.mass)
        values += [b.inertia[i][j] for i, j in INERTIA_SLOTS]
        if b.kind == "cable":
            values.append(b.get("length"))
            if b.elastic:
                values += [b.get("stiffness"), b.get("damping")]
        else:
            values += [c for _, point in b.attach for c in point]
        if b.kind == "quadrotor":
            values += list(b.get("drag"))
    return values
