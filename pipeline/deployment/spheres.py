"""Conservative sphere models of a robot (the cuRobo/VAMP representation) and a batch checker on them.

Each link is covered by k spheres so that every piece of what FCL tests lies inside ONE sphere: the mesh
triangles (a ball holding a triangle's three vertices holds the triangle, a ball being convex), cut into
small pieces first, and, for the primitives FCL treats as solids, cells filling their volume. Two links
can then only touch where two of their spheres overlap, so the checker never calls a colliding
configuration free (false negatives 0 against FCL on the same geometry and ACM); its price is false
positives.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.labelling.collision import AllowedCollisionMatrix, Pair, SelfCollisionChecker
from pipeline.labelling.robot import Element, Geometry, Robot

RADIUS_PAD = 1e-6  # metres added to every radius: round-off in FK must not open a gap at a touching contact
PIECE_SPAN = 0.5  # piece size / (link diameter / sqrt(k)): small beside the spheres, few pieces
ORDER_SAMPLES = 256  # uniform configurations that rank the link pairs for the early exit
PAIR_BLOCK = 1 << 19  # sphere pairs per numpy step: bounds memory whatever the batch size


@dataclass(frozen=True)
class LinkSpheres:
    """Spheres in one link's frame: centres (k, 3) and radii (k,)."""

    centres: np.ndarray
    radii: np.ndarray


def _roll(t: np.ndarray, first: np.ndarray) -> np.ndarray:
    """(t, 3, 3) triangles with their vertices rotated so that vertex `first` comes first."""
    return t[np.arange(len(t))[:, None], (first[:, None] + np.arange(3)) % 3]


def triangle_pieces(triangles: np.ndarray, max_edge: float) -> np.ndarray:
    """(pieces, 4, 3) convex pieces (triangles with a repeated vertex, or trapezoids) tiling the (t, 3, 3)
    triangles, each at most 2 * `max_edge` across. A thin triangle (shortest edge <= max_edge)
    is cut into strips parallel to that edge, one per max_edge of its length, not halved into ever thinner
    slivers; a fat one is halved at its longest edge until small or thin."""
    out = []
    while len(triangles):
        edges = np.linalg.norm(triangles[:, [1, 2, 0]] - triangles[:, [2, 0, 1]], axis=2)  # opposite vertex i
        small = edges.max(axis=1) <= max_edge
        out.append(np.concatenate([triangles[small], triangles[small, 2:]], axis=1))
        triangles, edges = triangles[~small], edges[~small]
        thin = edges.min(axis=1) <= max_edge
        t = _roll(triangles[thin], edges[thin].argmin(axis=1))  # vertex 0 faces the short edge
        n = np.ceil(edges[thin].max(axis=1) / max_edge).astype(int)
        row = np.repeat(np.arange(len(t)), n)
        s0 = ((np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)) / n[row])[:, None]
        s1 = s0 + 1 / n[row][:, None]
        a, ab, ac = t[row, 0], t[row, 1] - t[row, 0], t[row, 2] - t[row, 0]
        out.append(np.stack([a + s0 * ab, a + s0 * ac, a + s1 * ab, a + s1 * ac], axis=1))
        f = _roll(triangles[~thin], edges[~thin].argmax(axis=1))  # vertex 0 faces the long edge
        mid = (f[:, 1] + f[:, 2]) / 2
        triangles = np.concatenate(
            [np.stack([f[:, 0], f[:, 1], mid], axis=1), np.stack([f[:, 0], mid, f[:, 2]], axis=1)]
        )
    return np.concatenate(out)


def primitive_cells(element: Element, max_edge: float) -> np.ndarray:
    """(cells, 8, 3) corners, in the link frame, of the cells (edges at most `max_edge`) of a grid over a
    primitive's bounding box that meet the primitive: together they hold the solid."""
    if element.kind == "box":
        half = np.asarray(element.size, float) / 2
    elif element.kind == "cylinder":
        r, length = element.size
        half = np.array([r, r, length / 2])
    else:
        half = np.full(3, element.size[0])
    axes = [np.linspace(-h, h, max(1, int(np.ceil(2 * h / max_edge))) + 1) for h in half]
    lo = np.stack(np.meshgrid(*[a[:-1] for a in axes], indexing="ij"), -1).reshape(-1, 3)
    hi = np.stack(np.meshgrid(*[a[1:] for a in axes], indexing="ij"), -1).reshape(-1, 3)
    if element.kind != "box":
        # keep the cells whose point nearest the axis (cylinder) or centre (sphere) lies in the solid
        nearest = np.clip(0.0, lo, hi)[:, : 2 if element.kind == "cylinder" else 3]
        keep = np.linalg.norm(nearest, axis=1) <= element.size[0]
        lo, hi = lo[keep], hi[keep]
    corners = np.stack([np.where(np.array(c, bool), hi, lo) for c in np.ndindex(2, 2, 2)], axis=1)
    return corners @ element.origin[:3, :3].T + element.origin[:3, 3]


def link_pieces(elements: list[Element], max_edge: float) -> list[np.ndarray]:
    """(pieces, m, 3) point sets in the link frame whose convex hulls together hold what FCL tests of the
    link: its mesh surfaces (FCL's mesh test is a surface test) and its primitives' volumes (FCL's box,
    cylinder and sphere are solids)."""
    return [
        triangle_pieces(np.asarray(e.mesh.triangles, float), max_edge)
        if e.kind == "mesh"
        else primitive_cells(e, max_edge)
        for e in elements
    ]


def piece_size(elements: list[Element], k: int) -> float:
    """The `max_edge` a link's pieces are cut to for k spheres: PIECE_SPAN of the link's diameter / sqrt(k),
    the spacing of k spheres spread over a surface."""
    span = np.concatenate([e.enclosing_points() for e in elements])
    return PIECE_SPAN * float(np.linalg.norm(span.max(axis=0) - span.min(axis=0))) / np.sqrt(k)


def fit_link_spheres(elements: list[Element], k: int) -> LinkSpheres:
    """At most `k` spheres over the link's pieces (`link_pieces` cut to `piece_size`), each piece inside
    one: farthest-point k-centres on the pieces (Gonzalez: the next centre is the piece worst served so
    far, which bounds the largest radius, where k-means minimises a mean), each piece to the centre that
    holds it with the least radius, then each cluster's bounding-box centre and the radius to its
    farthest point. Deterministic."""
    pieces = link_pieces(elements, piece_size(elements, k))
    centroid = np.concatenate([p.mean(axis=1) for p in pieces])
    reach = np.concatenate(
        [np.linalg.norm(p - p.mean(axis=1, keepdims=True), axis=2).max(axis=1) for p in pieces]
    )
    k = min(k, len(centroid))
    # radius each piece needs from its centre so far (an upper bound: centroid distance + piece reach)
    need, label = np.full(len(centroid), np.inf), np.zeros(len(centroid), int)
    worst = int(np.argmax(np.linalg.norm(centroid - centroid.mean(axis=0), axis=1) + reach))
    for j in range(k):
        d = np.linalg.norm(centroid - centroid[worst], axis=1) + reach
        better = d < need
        need[better], label[better] = d[better], j
        worst = int(np.argmax(need))
    label = np.unique(label, return_inverse=True)[1]  # a centre that won no piece would have no sphere
    k = int(label.max()) + 1
    points = np.concatenate([p.reshape(-1, 3) for p in pieces])
    point_label = np.repeat(label, np.concatenate([np.full(len(p), p.shape[1]) for p in pieces]))
    lo, hi = np.full((k, 3), np.inf), np.full((k, 3), -np.inf)
    np.minimum.at(lo, point_label, points)
    np.maximum.at(hi, point_label, points)
    centres = (lo + hi) / 2
    radii = np.zeros(k)
    np.maximum.at(radii, point_label, np.linalg.norm(points - centres[point_label], axis=1))
    return LinkSpheres(centres, radii + RADIUS_PAD)


def fit_spheres(
    robot: Robot, spheres_per_link: int, geometry: Geometry = "precise"
) -> dict[str, LinkSpheres]:
    """Every link that has geometry of this kind, with its cover of `spheres_per_link` spheres (fewer
    only where the link has fewer pieces); see `fit_link_spheres`."""
    return {
        link: fit_link_spheres(elements, spheres_per_link)
        for link, elements in robot.link_elements(geometry).items()
    }


def rigid_pairs(robot: Robot, pairs: list[Pair]) -> list[Pair]:
    """The pairs whose relative pose no configuration joint changes (the same joints move both links):
    FCL gives them one answer at every configuration."""
    moving = robot.moving_joints()
    return [(a, b) for a, b in pairs if moving[a] == moving[b]]


def _bounding_sphere(spheres: LinkSpheres) -> tuple[np.ndarray, float]:
    """A sphere (centre, radius) enclosing all of a link's spheres."""
    lo = (spheres.centres - spheres.radii[:, None]).min(axis=0)
    hi = (spheres.centres + spheres.radii[:, None]).max(axis=0)
    centre = (lo + hi) / 2
    return centre, float((np.linalg.norm(spheres.centres - centre, axis=1) + spheres.radii).max())


class SphereChecker:
    """Label configurations as self-colliding (True) or free from sphere covers of the links
    (`fit_spheres`): a link pair enabled in `acm` collides where a sphere of one overlaps or touches a
    sphere of the other. Never misses a collision FCL finds on the same geometry and ACM.

    Enabled pairs in a fixed relative pose (`rigid_pairs`) are left out once FCL finds them free at the
    default configuration, so free at every one: their spheres, inflated, would overlap everywhere. A
    bounding sphere per link (holding its spheres) skips link pairs that are far apart; link pairs are
    tested in order of how often their spheres overlap on ORDER_SAMPLES uniform configurations, a
    configuration leaving the test at its first hit.

    Parameters
    ----------
    robot : Robot
        The robot whose links are covered.
    acm : AllowedCollisionMatrix
        The link pairs that may collide (its enabled pairs are tested).
    spheres_per_link : int
        Spheres fitted to each link.
    geometry : {"precise", "simplified"}
        Which of the robot's collision models the spheres cover.
    exact : SelfCollisionChecker, optional
        FCL's checker on this geometry, for the rigid pairs (built when None).
    """

    def __init__(
        self,
        robot: Robot,
        acm: AllowedCollisionMatrix,
        spheres_per_link: int,
        geometry: Geometry = "precise",
        exact: SelfCollisionChecker | None = None,
    ):
        self.robot = robot
        self.acm = acm
        self.spheres = fit_spheres(robot, spheres_per_link, geometry)
        self.links = tuple(l for l in robot.link_names if l in self.spheres)
        rigid = rigid_pairs(robot, acm.enabled)
        exact = exact if exact is not None else SelfCollisionChecker(robot, geometry, acm)
        at_default = exact.pair_collisions(robot.default_configuration()[None], rigid)[0]
        self.left_out = [p for p, hit in zip(rigid, at_default) if not hit]
        pairs = [p for p in acm.enabled if p not in set(self.left_out)]

        index = {l: i for i, l in enumerate(self.links)}
        counts = [len(self.spheres[l].radii) for l in self.links]
        first = np.concatenate([[0], np.cumsum(counts)])
        self._sphere_link = np.repeat(np.arange(len(self.links)), counts)
        self._centres = np.concatenate([self.spheres[l].centres for l in self.links])
        radii = np.concatenate([self.spheres[l].radii for l in self.links])
        bounds = [_bounding_sphere(self.spheres[l]) for l in self.links]
        self._bound_centres = np.array([c for c, _ in bounds])
        self._bound_radii = np.array([r for _, r in bounds])
        # the pairs in ACM order, to measure how often they overlap; then in that order, for the early exit
        self._set_pairs(pairs, index, first, radii, max(counts) ** 2)
        self._set_pairs(self._by_overlap(), index, first, radii, max(counts) ** 2)

    def _set_pairs(
        self, pairs: list[Pair], index: dict[str, int], first: np.ndarray, radii: np.ndarray, width: int
    ) -> None:
        """Index arrays of the link pairs and, per link pair, of its sphere pairs (global sphere indices),
        padded to one width with a pair whose squared reach (-1) no squared distance is under."""
        self.pairs = pairs
        self._la = np.array([index[a] for a, _ in pairs], int)
        self._lb = np.array([index[b] for _, b in pairs], int)
        self._reach_bound2 = (self._bound_radii[self._la] + self._bound_radii[self._lb]) ** 2
        self._sa, self._sb = np.zeros((len(pairs), width), int), np.zeros((len(pairs), width), int)
        self._reach2 = np.full((len(pairs), width), -1.0)
        for p, (a, b) in enumerate(zip(self._la, self._lb)):
            ia, ib = np.meshgrid(np.arange(first[a], first[a + 1]), np.arange(first[b], first[b + 1]))
            m = ia.size
            self._sa[p, :m], self._sb[p, :m] = ia.ravel(), ib.ravel()
            self._reach2[p, :m] = (radii[ia.ravel()] + radii[ib.ravel()]) ** 2

    def _by_overlap(self) -> list[Pair]:
        """The tested pairs, most often overlapping first on seeded uniform samples."""
        q = self.robot.sample(ORDER_SAMPLES, np.random.default_rng(0))
        rate = self.pair_overlaps(q, self.pairs).mean(axis=0)
        return [self.pairs[p] for p in np.argsort(rate, kind="stable")[::-1]]

    def pair_overlaps(self, q: np.ndarray, pairs: list[Pair]) -> np.ndarray:
        """(n, len(pairs)) bool, every pair tested (no early exit): where some sphere of one link of the
        pair overlaps some sphere of the other. `pairs` from `self.pairs`."""
        q = self.robot.validate_q(q)
        centres, bound = self._world(q)
        index = {p: i for i, p in enumerate(self.pairs)}
        rows = np.arange(len(q))
        hits = [self._pair_hits(centres, bound, rows, [index[p]]) for p in pairs]
        return np.stack(hits, axis=1) if hits else np.zeros((len(q), 0), bool)

    @property
    def n_spheres(self) -> int:
        """Spheres over all links."""
        return len(self._centres)

    @property
    def n_sphere_pairs(self) -> int:
        """Sphere pairs over every tested link pair."""
        return int((self._reach2 >= 0).sum())

    def _world(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World centres of every sphere (n, n_spheres, 3) and of every link's bounding sphere (n, links, 3)."""
        world = self.robot.fk(q, self.links)
        R, t = world[..., :3, :3], world[..., :3, 3]
        bound = np.einsum("nlij,lj->nli", R, self._bound_centres) + t
        s = self._sphere_link
        return np.einsum("nsij,sj->nsi", R[:, s], self._centres) + t[:, s], bound

    def _pair_hits(self, centres: np.ndarray, bound: np.ndarray, rows: np.ndarray, pairs) -> np.ndarray:
        """(len(rows),) bool: configurations `rows` of the batch where some sphere pair of the link pairs
        `pairs` (indices into self.pairs) overlaps."""
        pairs = np.asarray(pairs, int)
        d = bound[rows[:, None], self._la[pairs]] - bound[rows[:, None], self._lb[pairs]]
        r, c = np.nonzero(np.einsum("npi,npi->np", d, d) <= self._reach_bound2[pairs])
        c = pairs[c]
        hit = np.zeros(len(rows), bool)
        flat = centres.reshape(-1, 3)
        n_spheres = centres.shape[1]
        step = max(1, PAIR_BLOCK // self._sa.shape[1])
        for i in range(0, len(r), step):
            ri, ci = rows[r[i : i + step], None] * n_spheres, c[i : i + step]
            d = flat[ri + self._sa[ci]] - flat[ri + self._sb[ci]]
            hit[r[i : i + step][(np.einsum("mwi,mwi->mw", d, d) <= self._reach2[ci]).any(axis=1)]] = True
        return hit

    def check(self, q: np.ndarray) -> np.ndarray:
        """Whether each configuration collides by the sphere covers.

        Parameters
        ----------
        q : np.ndarray
            (n, dof) joint angles in radians, the robot's joint order.

        Returns
        -------
        np.ndarray
            (n,) bool, True where some sphere pair of a tested link pair overlaps or touches.
        """
        q = self.robot.validate_q(q)
        out = np.zeros(len(q), bool)
        if not self.pairs or not len(q):
            return out
        centres, bound = self._world(q)
        active, start, size = np.arange(len(q)), 0, 1
        # chunks of 1, 2, 4, ... link pairs: the first few, most often overlapping, settle most configurations
        while start < len(self.pairs) and len(active):
            chunk = np.arange(start, min(start + size, len(self.pairs)))
            out[active] = self._pair_hits(centres, bound, active, chunk)
            active, start, size = active[~out[active]], start + size, 2 * size
        return out


def tight_pairs(cover: SphereChecker, q_free: np.ndarray, target_fpr: float) -> list[Pair]:
    """The link pairs the cover cannot resolve: taken greedily, most often overlapping on the free
    configurations `q_free` first, until the spheres of the pairs left overlap on at most `target_fpr` of
    them (the share of free configurations the cover alone would call colliding)."""
    overlaps = cover.pair_overlaps(q_free, cover.pairs)
    order = np.argsort(-overlaps.mean(axis=0), kind="stable")
    left = np.ones(len(cover.pairs), bool)
    for p in order:
        if overlaps[:, left].any(axis=1).mean() <= target_fpr:
            break
        left[p] = False
    return [pair for pair, keep in zip(cover.pairs, left) if not keep]


class SpheresWithExact:
    """Sphere covers where they resolve, an exact check where they cannot: the pairs `tight_pairs` finds
    go to the compiled exact checker (Pinocchio + coal on those pairs alone), the rest to the spheres.
    A configuration the spheres flag collides (conservative); one they pass is asked of coal on the tight
    pairs. No false negative against FCL on the same geometry (spheres hold every triangle, coal is the
    labels' checker); false positives only where the resolved pairs' spheres overlap.

    Parameters
    ----------
    robot, acm, spheres_per_link, geometry
        As SphereChecker.
    q_free : np.ndarray
        Free configurations the tight pairs are measured on (the labels' own, or drawn and labelled).
    target_fpr : float
        The share of `q_free` the spheres left may call colliding.
    exact : SelfCollisionChecker, optional
        FCL's checker on this geometry, for the covers' rigid pairs (built when None).
    """

    def __init__(
        self,
        robot: Robot,
        acm: AllowedCollisionMatrix,
        spheres_per_link: int,
        q_free: np.ndarray,
        target_fpr: float,
        geometry: Geometry = "precise",
        exact: SelfCollisionChecker | None = None,
    ):
        from pipeline.labelling.fast_exact import FastChecker

        full = SphereChecker(robot, acm, spheres_per_link, geometry, exact)
        self.tight = tight_pairs(full, q_free, target_fpr)
        tight = set(self.tight)

        def only(keep) -> AllowedCollisionMatrix:  # the matrix with every other pair disabled
            others = {p: "left to the other checker" for p in acm.enabled if not keep(p)}
            return AllowedCollisionMatrix(acm.links, {**acm.disabled, **others}, acm.fractions, acm.n_samples)

        self.spheres = SphereChecker(robot, only(lambda p: p not in tight), spheres_per_link, geometry, exact)
        self.coal = FastChecker(robot, geometry, only(lambda p: p in tight)) if tight else None

    def check(self, q: np.ndarray) -> np.ndarray:
        """(n,) bool, True = self-collision: the spheres on the pairs they resolve, then coal on the
        tight pairs for the configurations the spheres pass."""
        hit = self.spheres.check(q)
        if self.coal is not None and not hit.all():
            q = np.asarray(q, np.float64)
            hit[~hit] = self.coal.check(q[~hit])
        return hit
