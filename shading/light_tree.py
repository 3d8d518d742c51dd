"""A light BVH for choosing one light among many at a shading point.

Conty Estevez & Kulla 2018, "Importance Sampling of Many Lights with
Adaptive Tree Splitting" (HPG), Sec. 4: the lights are the leaves of a
binary tree whose every node bounds its lights' positions (a box), their
emitting orientations (a cone: an axis and a half-angle theta_o around it
holding every light's normal, and theta_e, how far past its normal a light
emits) and their summed power phi; a light is chosen by walking from the
root, at each node taking a child with probability proportional to its
*importance* at the shading point (their Eq. 3):

    I = phi |cos theta_i'| cos theta' / d^2,
    theta' = max(0, theta - theta_o - theta_u),  I = 0 where theta' >= theta_e,
    theta_i' = max(0, theta_i - theta_u),

where theta is the angle between the cone's axis and the direction from
the box's centre toward the point, theta_u the half-angle the box's
bounding sphere subtends from the point, theta_i the angle between the
point's normal and the direction toward the box's centre, d the distance
to the centre (clamped below at the bounding sphere's radius, so that the
importance of a node around the point stays finite).  |cos theta_i'| is
replaced by its bound min(1, |cos theta_i| + sin theta_u), which needs no
square root (the walk evaluates two importances per level: their cost is
the sampler's); any importance that is 0 only where the node's light is
gives an unbiased estimator, its accuracy only the variance.  The chosen light's
probability is the product of the choices along its path, evaluated
exactly by walking the same path again (:meth:`LightTree.pmf`): what
multiple importance sampling needs.  Where the normal is zero (a point in
a medium) the cosine of the normal is 1; it is |cos| so that light behind
a transmitting surface is chosen too.

One addition for the seed's windowed lights: a node also bounds its
lights' radius of influence R (plugins.emitters: the window
saturate(1 - (d / R)^4)^2 is exactly 0 from d = R on, and grows with R),
and its importance is multiplied by that window at the distance from the
point to the node's bounding sphere, an upper bound of every light's
window in it.  A
node that no light of it can reach gets importance 0: such lights are
never chosen where they cannot contribute, and the estimator stays
unbiased (a light is left out only where its light is exactly 0).

The tree is built on the host (numpy), four children a node: each node's
lights split at the median of their centres along the longest axis of
their extent, each half again (a balanced tree: at most 16 levels, so a
light's path fits one 32-bit word of 2-bit child indices, as pbrt-v4's
BVHLightSampler stores its binary one); it is walked on the device in one
symbolic loop, each node read as 4-float packets (a packet gather costs
about what two single gathers do).  Four children a level instead of two
walk half the levels for the same importances evaluated: on the bench's
many-lights hall (1024 lights) the choice took 93 ms per 4 M points
binary, 75 ms 4-wide (2 cores), and path_ref's sample 1.05-1.12x a uniform one against 1.17-1.23x.
"""
from __future__ import annotations

import math

import drjit as dr
import numpy as np

from shading import arrays

#: Marks a node that is not a leaf in LightTree.light.
INNER = 0xFFFFFFFF

#: Children per inner node (a 4-wide tree walks half the levels of a
#: binary one, and its four importances per level are independent work).
ARITY = 4

#: Deepest tree (a light's path is 2 bits a level of one UInt32).
MAX_DEPTH = 16

#: Floor of the squared distance in the importance (a light at the point).
D2_MIN = 1e-12

ONE_MINUS_EPS = float(np.nextafter(np.float32(1), np.float32(0)))


# ------------------------------------------------------------------ host side
def _unit(v):
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else np.array([0.0, 0.0, 1.0])


def cone_union(a, theta_a, b, theta_b):
    """The smallest cone (unit axis, half-angle) holding the cones (a,
    theta_a) and (b, theta_b) of unit axes: its half-angle spans both
    outer edges, (theta_a + angle(a, b) + theta_b) / 2, and its axis is a
    turned toward b by the half-angle minus theta_a; pi (every direction)
    where that reaches pi."""
    if theta_a < theta_b:
        a, theta_a, b, theta_b = b, theta_b, a, theta_a
    between = math.acos(max(-1.0, min(1.0, float(np.dot(a, b)))))
    if min(between + theta_b, math.pi) <= theta_a:
        return a, theta_a                              # a holds b
    theta = 0.5 * (theta_a + between + theta_b)
    if theta >= math.pi:
        return a, math.pi
    turn = theta - theta_a
    w = b - a * float(np.dot(a, b))                    # toward b, orthogonal to a
    if float(np.linalg.norm(w)) < 1e-12:
        return a, math.pi                              # opposite axes
    w = _unit(w)
    return _unit(a * math.cos(turn) + w * math.sin(turn)), theta


class Bounds:
    """What the tree knows of each light (numpy arrays, L lights): box
    ``lo``, ``hi`` (L, 3); cone ``axis`` (L, 3) with half-angles ``theta_o``,
    ``theta_e`` (L,) in radians; ``phi`` (L,) >= 0 its intensity scale
    (W/sr along its axis: a punctual light's intensity, a flat area light's
    radiance times its area); ``reach`` (L,) its radius of influence (inf
    for none)."""

    def __init__(self, lo, hi, axis, theta_o, theta_e, phi, reach):
        self.lo = np.asarray(lo, np.float64).reshape(-1, 3)
        self.hi = np.asarray(hi, np.float64).reshape(-1, 3)
        self.axis = np.asarray(axis, np.float64).reshape(-1, 3)
        self.theta_o = np.asarray(theta_o, np.float64).ravel()
        self.theta_e = np.asarray(theta_e, np.float64).ravel()
        self.phi = np.asarray(phi, np.float64).ravel()
        self.reach = np.asarray(reach, np.float64).ravel()

    def __len__(self):
        return len(self.phi)


#: Floats per node in LightTree's packed layout (three packets of four).
NODE_FLOATS = 12


def _split(ids, centre):
    """``ids`` in two halves at the median of their centres along the
    longest axis of the centres' extent."""
    c = centre[ids]
    ax = int(np.argmax(c.max(axis=0) - c.min(axis=0)))
    order = ids[np.argsort(c[:, ax], kind="stable")]
    half = len(order) // 2
    return order[:half], order[half:]


def build(b: Bounds):
    """The tree of the lights ``b`` as numpy arrays, ARITY children a node
    (fewer where it has fewer lights) in consecutive slots, the root in
    slot 0: per node ``lo``, ``hi`` (its box), ``axis``, ``theta_o``,
    ``theta_e``, ``phi`` (the sum of its lights'), ``reach`` (their
    largest), ``child`` (its first child, or for a leaf its light),
    ``count`` (its children), ``leaf``; per light ``trail`` (its path from
    the root: the k-th step's child index in bits 2k, 2k + 1)."""
    L = len(b)
    if L == 0:
        raise ValueError("light_tree.build: no lights")
    M = 2 * L - 1
    out = {"lo": np.zeros((M, 3)), "hi": np.zeros((M, 3)), "axis": np.zeros((M, 3)),
           "theta_o": np.zeros(M), "theta_e": np.zeros(M), "phi": np.zeros(M),
           "reach": np.zeros(M), "child": np.zeros(M, np.uint32),
           "count": np.zeros(M, np.uint32), "leaf": np.zeros(M, bool)}
    trail = np.zeros(L, dtype=np.uint64)
    centre = 0.5 * (b.lo + b.hi)
    free = [1]                                         # next unused slot

    def make(ids, k, depth, bits):
        if depth > MAX_DEPTH:
            raise RuntimeError("light_tree.build: deeper than %d levels" % MAX_DEPTH)
        out["lo"][k], out["hi"][k] = b.lo[ids].min(axis=0), b.hi[ids].max(axis=0)
        if len(ids) == 1:
            i = int(ids[0])
            trail[i] = bits
            out["axis"][k] = _unit(b.axis[i])
            for f in ("theta_o", "theta_e", "phi", "reach"):
                out[f][k] = getattr(b, f)[i]
            out["child"][k], out["leaf"][k] = i, True
            return
        if len(ids) <= ARITY:
            groups = [ids[g:g + 1] for g in range(len(ids))]
        else:
            groups = [q for h in _split(ids, centre) for q in _split(h, centre)]
        first = free[0]
        free[0] += len(groups)
        for g, q in enumerate(groups):
            make(q, first + g, depth + 1, bits | (g << (2 * depth)))
        kids = range(first, first + len(groups))
        lit = [j for j in kids if out["phi"][j] > 0] or list(kids)
        axis, theta_o = out["axis"][lit[0]], out["theta_o"][lit[0]]
        for j in lit[1:]:
            axis, theta_o = cone_union(axis, theta_o, out["axis"][j], out["theta_o"][j])
        out["axis"][k], out["theta_o"][k] = axis, theta_o
        out["theta_e"][k] = max(out["theta_e"][j] for j in kids)
        out["phi"][k] = sum(out["phi"][j] for j in kids)
        out["reach"][k] = max(out["reach"][j] for j in kids)
        out["child"][k], out["count"][k] = first, len(groups)

    make(np.arange(L), 0, 0, 0)
    n = free[0]
    for key in out:
        out[key] = out[key][:n]
    out["trail"] = trail.astype(np.uint32)
    return out


def pack(t):
    """The nodes of a :func:`build` tree as NODE_FLOATS floats each (flat,
    node-major), three packets: [centre, bounding-sphere radius], [phi,
    1 / reach, cos theta_e, sin theta_o], [axis, cos theta_o] (a tree of
    omnidirectional lights reads the first two only)."""
    centre = 0.5 * (t["lo"] + t["hi"])
    r_b = 0.5 * np.linalg.norm(t["hi"] - t["lo"], axis=1)
    theta_o = np.minimum(t["theta_o"], math.pi)
    with np.errstate(divide="ignore"):
        inv_reach = np.where(np.isfinite(t["reach"]), 1.0 / t["reach"], 0.0)
    cols = [centre[:, 0], centre[:, 1], centre[:, 2], r_b,
            t["phi"], inv_reach, np.cos(np.minimum(t["theta_e"], math.pi)), np.sin(theta_o),
            t["axis"][:, 0], t["axis"][:, 1], t["axis"][:, 2], np.cos(theta_o)]
    return np.stack(cols, axis=1).astype(np.float32).ravel()


# ---------------------------------------------------------------- device side
def _cos_minus(cos_a, sin_a, cos_b, sin_b):
    """(cos, sin) of max(a - b, 0) for angles a, b in [0, pi]."""
    pos = cos_a < cos_b                                      # a > b
    c = dr.select(pos, cos_a * cos_b + sin_a * sin_b, 1.0)
    s = dr.select(pos, sin_a * cos_b - cos_a * sin_b, 0.0)
    return c, s


def importance(p, n, centre, r_b, axis, cos_o, sin_o, cos_e, phi, inv_reach, omni=False,
               has_n=None):
    """The importance (Conty Estevez & Kulla 2018, Eq. 3, with the window
    of the module docstring) of nodes of bounding sphere (centre, r_b),
    cone (axis, cos_o = cos theta_o, sin_o = sin theta_o, cos_e = cos
    theta_e), power phi and 1 / reach (0 for no reach) at points ``p`` of
    unit normal ``n`` (zero for none): >= 0, 0 where no light of the node
    can reach the point.  The distance to the node is bounded below by
    the sphere's (r_b) and the window read at the distance to the sphere.
    ``omni``: every cone is the whole sphere (theta_o = pi), so the
    orientation factor is 1 and is not computed.  ``has_n``: the mask of
    non-zero normals, if the caller has it (a walk computes it once)."""
    v = p - centre
    dist2 = dr.squared_norm(v)
    inv_dist = dr.rsqrt(dr.maximum(dist2, 1e-30))
    dist = dist2 * inv_dist
    # sin theta_u, the half-angle the bounding sphere subtends (1 inside it)
    sin_u = dr.minimum(r_b * inv_dist, 1.0)
    # |cos theta_i'| <= |cos theta_i| + sin theta_u (cos(a - b) <= cos a +
    # sin b): the bound, without a square root, is 0 only for a point
    # light exactly in the tangent plane
    cos_i = dr.abs(dr.dot(n, v)) * inv_dist
    if has_n is None:
        has_n = dr.squared_norm(n) > 0
    cos_ip = dr.select(has_n, dr.minimum(cos_i + sin_u, 1.0), 1.0)
    # the window at the distance to the bounding sphere
    gap = dr.maximum(dist - r_b, 0.0)
    x2 = dr.square(gap * inv_reach)
    window = dr.square(dr.maximum(1.0 - dr.square(x2), 0.0))
    d2 = dr.maximum(dr.maximum(dist2, dr.square(r_b)), D2_MIN)
    value = phi * cos_ip * window * dr.rcp(d2)
    ok = x2 < 1.0                              # false for a NaN or infinite point too
    if not omni:
        # theta' = max(0, theta - theta_o - theta_u): 0 within the cone
        cos_u = dr.safe_sqrt(1.0 - dr.square(sin_u))
        cos_w = dr.clip(dr.dot(axis, v) * inv_dist, -1.0, 1.0)
        sin_w = dr.safe_sqrt(1.0 - dr.square(cos_w))
        c1, s1 = _cos_minus(cos_w, sin_w, cos_o, sin_o)
        cos_p, _ = _cos_minus(c1, s1, cos_u, sin_u)
        cos_p = dr.select(dist <= r_b, 1.0, cos_p)
        value = value * dr.maximum(cos_p, 0.0)
        ok &= cos_p > cos_e
    return dr.select(ok, value, 0.0)


#: The child word of a node: bit 31 marks a leaf (bits 0-30: its light),
#: else bits 29-30 hold its child count - 1 and bits 0-28 its first child.
LEAF_BIT, COUNT_SHIFT, FIRST_MASK = 31, 29, (1 << 29) - 1


class LightTree:
    """A :func:`build` tree on the device, nodes packed by :func:`pack`
    (read as three 4-float packets per node, two where every light is
    omnidirectional: the children of a node are consecutive); ``like``: an
    array of the backend to use (default shading.arrays.backend())."""

    def __init__(self, bounds: Bounds, like=None):
        self.m = m = arrays.backend(like)
        t = build(bounds)
        self.size = len(bounds)
        self.nodes = len(t["phi"])
        if self.nodes > FIRST_MASK:
            raise ValueError("light_tree: %d nodes, at most %d" % (self.nodes, FIRST_MASK))
        self.omni = bool(np.all(t["theta_o"] >= math.pi))
        self.data = m.Float(pack(t))
        word = np.where(t["leaf"], t["child"] | np.uint32(1 << LEAF_BIT),
                        t["child"] | ((np.maximum(t["count"], 1) - 1).astype(np.uint32)
                                      << np.uint32(COUNT_SHIFT)))
        self.child = m.UInt32(word.astype(np.uint32))
        self.trail = m.UInt32(t["trail"])
        self.host = t

    def _importance(self, p, n, node, active, has_n=None):
        # in bounds: node < self.nodes (a child slot of the tree); packets
        # 3 node .. 3 node + 2 of self.data
        P, V = self.m.Array4f, self.m.Array3f
        a = dr.gather(P, self.data, 3 * node, active)
        b = dr.gather(P, self.data, 3 * node + 1, active)
        c = a if self.omni else dr.gather(P, self.data, 3 * node + 2, active)
        return dr.select(active, importance(p, n, V(a.x, a.y, a.z), a.w, V(c.x, c.y, c.z),
                                            c.w, b.w, b.z, b.x, b.y, self.omni, has_n), 0.0)

    def _word(self, node, active):
        """The child word of ``node`` (LEAF_BIT, COUNT_SHIFT, FIRST_MASK)."""
        # in bounds: node < self.nodes
        return dr.gather(self.m.UInt32, self.child, node, active)

    def _walk(self, p, n, active, choose, state, label):
        """Walk from the root to a leaf: per inner node, its children's
        importances (a list of ARITY, 0 past its count) and choose(imp,
        total, state) -> (the child taken, its importance, state); returns
        (leaf's light, probability of the path, 0 where it ended at a node
        whose children have no importance)."""
        m = self.m
        active = m.Bool(active)
        node = dr.zeros(m.UInt32, dr.width(active))
        pmf = dr.select(active, m.Float(1.0), 0.0)
        word = self._word(node, active)
        has_n = dr.squared_norm(n) > 0

        def cond(node, pmf, word, state):
            return active & ((word >> LEAF_BIT) == 0) & (pmf > 0)

        def body(node, pmf, word, state):
            act = active & ((word >> LEAF_BIT) == 0) & (pmf > 0)
            first = word & FIRST_MASK
            count = ((word >> COUNT_SHIFT) & 3) + 1
            imp = [self._importance(p, n, first + j, act & (j < count), has_n)
                   for j in range(ARITY)]
            total = imp[0] + imp[1] + imp[2] + imp[3]
            k, mine, state = choose(imp, total, state)
            # a NaN point or u compares false everywhere and picks the last
            # slot: kept within the node's children (its importance, 0,
            # then ends the walk)
            k = dr.minimum(k, count - 1)
            pmf = dr.select(total > 0, pmf * mine / dr.select(total > 0, total, 1.0), 0.0)
            node = first + k
            word = self._word(node, act)
            return node, pmf, word, state

        node, pmf, word, state = dr.while_loop((node, pmf, word, state), cond, body,
                                               label=label)
        ok = active & ((word >> LEAF_BIT) == 1) & (pmf > 0)
        return (dr.select(ok, word & ((1 << LEAF_BIT) - 1), 0), dr.select(ok, pmf, 0.0))

    def sample(self, p, n, u, active=True):
        """(tree light, probability) chosen at points ``p`` of unit normal
        ``n`` with the uniform ``u``; probability 0 where no light has any
        importance there (the light then is meaningless)."""
        m = self.m

        def choose(imp, total, u):
            # the child whose interval of the cumulative importances holds
            # u * total (a child of importance 0 has an empty interval)
            t = u * total
            s1 = imp[0]
            s2 = s1 + imp[1]
            s3 = s2 + imp[2]
            k = dr.select(t < s1, m.UInt32(0), dr.select(t < s2, m.UInt32(1),
                                                          dr.select(t < s3, m.UInt32(2),
                                                                    m.UInt32(3))))
            lo = dr.select(k == 0, 0.0, dr.select(k == 1, s1, dr.select(k == 2, s2, s3)))
            mine = dr.select(k == 0, imp[0], dr.select(k == 1, imp[1],
                                                       dr.select(k == 2, imp[2], imp[3])))
            u = dr.minimum((t - lo) / dr.maximum(mine, 1e-30), ONE_MINUS_EPS)
            return k, mine, dr.maximum(u, 0.0)

        return self._walk(p, n, active, choose, m.Float(u), "light tree sample")

    def pmf(self, p, n, light, active=True):
        """The probability that :meth:`sample` at ``p``, ``n`` chooses the
        tree light ``light`` (UInt32 < size)."""
        m = self.m
        active = m.Bool(active)
        # in bounds: light < self.size (the caller's tree lights)
        bits = dr.gather(m.UInt32, self.trail, light, active)

        def choose(imp, total, bits):
            k = bits & 3
            mine = dr.select(k == 0, imp[0], dr.select(k == 1, imp[1],
                                                       dr.select(k == 2, imp[2], imp[3])))
            return k, mine, bits >> 2

        return self._walk(p, n, active, choose, bits, "light tree pmf")[1]
