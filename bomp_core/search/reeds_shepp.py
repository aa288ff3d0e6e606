"""Reeds–Shepp paths: shortest paths for a car that drives forward and backward with a minimum
turning radius r, made of at most five arcs and straights (Reeds & Shepp, 1990).

The formulas are the paper's section 8 in the form OMPL's ReedsSheppStateSpace uses: a handful of
base words (LSL, LSR, LRL, LRLR twice, LRSL, LRSR, LRSLR) solved in closed form, and the other
words obtained from them by three symmetries of the problem:

- time flip: (x, y, φ) → (−x, y, −φ), every length changes sign (forward ↔ reverse);
- reflection: (x, y, φ) → (x, −y, −φ), L ↔ R;
- backwards: (x, y, φ) → (x cos φ + y sin φ, x sin φ − y cos φ, φ), the word is read in reverse.

Lengths are in units of r inside this module's solvers and in metres in the public API. A segment's
length is signed: positive drives forward, negative in reverse. No PyPI package for this is on the
registry list the project may use, hence this small implementation; the tests check every
candidate's endpoint by exact integration, so a wrong formula cannot go unnoticed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

# Slack on sign tests of the closed-form solutions: a length of −1e-10 is a zero-length segment.
_ZERO = 1e-10
_HALF_PI = 0.5 * math.pi

Word = tuple[str, ...]
Lengths = tuple[float, ...]


@dataclass(frozen=True)
class ReedsSheppPath:
    """A word over {L, S, R} with one signed length (metres) per letter; radius_m is the arc radius."""

    kinds: Word
    lengths_m: Lengths
    radius_m: float

    @property
    def length_m(self) -> float:
        return sum(abs(s) for s in self.lengths_m)

    @property
    def gear_changes(self) -> int:
        signs = [s > 0 for s in self.lengths_m if abs(s) > 1e-9]
        return sum(a != b for a, b in zip(signs, signs[1:]))

    def pieces(self) -> tuple[tuple[float, float], ...]:
        """(signed curvature 1/m, signed length m) per segment, zero-length segments dropped."""
        curvature = {"L": 1.0 / self.radius_m, "S": 0.0, "R": -1.0 / self.radius_m}
        return tuple((curvature[k], s) for k, s in zip(self.kinds, self.lengths_m) if abs(s) > 1e-12)


def _mod2pi(x: float) -> float:
    """Wrap to [−π, π] (the OMPL convention the formulas assume)."""
    v = math.fmod(x, 2.0 * math.pi)
    if v < -math.pi:
        v += 2.0 * math.pi
    elif v > math.pi:
        v -= 2.0 * math.pi
    return v


def _polar(x: float, y: float) -> tuple[float, float]:
    return math.hypot(x, y), math.atan2(y, x)


def _tau_omega(u: float, v: float, xi: float, eta: float, phi: float) -> tuple[float, float]:
    delta = _mod2pi(u - v)
    a = math.sin(u) - math.sin(delta)
    b = math.cos(u) - math.cos(delta) - 1.0
    t1 = math.atan2(eta * a - xi * b, xi * a + eta * b)
    t2 = 2.0 * (math.cos(delta) - math.cos(v) - math.cos(u)) + 3.0
    tau = _mod2pi(t1 + math.pi) if t2 < 0 else _mod2pi(t1)
    return tau, _mod2pi(tau - u + v - phi)


# ---------------------------------------------------------------- base words (paper section 8)
def _lp_sp_lp(x: float, y: float, phi: float) -> Lengths | None:  # 8.1
    u, t = _polar(x - math.sin(phi), y - 1.0 + math.cos(phi))
    if t >= -_ZERO:
        v = _mod2pi(phi - t)
        if v >= -_ZERO:
            return (t, u, v)
    return None


def _lp_sp_rp(x: float, y: float, phi: float) -> Lengths | None:  # 8.2
    u1, t1 = _polar(x + math.sin(phi), y - 1.0 - math.cos(phi))
    u1 *= u1
    if u1 < 4.0:
        return None
    u = math.sqrt(u1 - 4.0)
    t = _mod2pi(t1 + math.atan2(2.0, u))
    v = _mod2pi(t - phi)
    return (t, u, v) if t >= -_ZERO and v >= -_ZERO else None


def _lp_rm_l(x: float, y: float, phi: float) -> Lengths | None:  # 8.3
    u1, theta = _polar(x - math.sin(phi), y - 1.0 + math.cos(phi))
    if u1 > 4.0:
        return None
    u = -2.0 * math.asin(0.25 * u1)
    t = _mod2pi(theta + 0.5 * u + math.pi)
    v = _mod2pi(phi - t + u)
    return (t, u, v) if t >= -_ZERO and u <= _ZERO else None


def _lp_rup_lum_rm(x: float, y: float, phi: float) -> Lengths | None:  # 8.7
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho = 0.25 * (2.0 + math.hypot(xi, eta))
    if rho > 1.0:
        return None
    u = math.acos(rho)
    t, v = _tau_omega(u, -u, xi, eta, phi)
    return (t, u, -u, v) if t >= -_ZERO and v <= _ZERO else None


def _lp_rum_lum_rp(x: float, y: float, phi: float) -> Lengths | None:  # 8.8
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho = (20.0 - xi * xi - eta * eta) / 16.0
    if not 0.0 <= rho <= 1.0:
        return None
    u = -math.acos(rho)
    if u < -_HALF_PI:
        return None
    t, v = _tau_omega(u, u, xi, eta, phi)
    return (t, u, u, v) if t >= -_ZERO and v >= -_ZERO else None


def _lp_rm_sm_lm(x: float, y: float, phi: float) -> Lengths | None:  # 8.9
    rho, theta = _polar(x - math.sin(phi), y - 1.0 + math.cos(phi))
    if rho < 2.0:
        return None
    r = math.sqrt(rho * rho - 4.0)
    u = 2.0 - r
    t = _mod2pi(theta + math.atan2(r, -2.0))
    v = _mod2pi(phi - _HALF_PI - t)
    return (t, -_HALF_PI, u, v) if t >= -_ZERO and u <= _ZERO and v <= _ZERO else None


def _lp_rm_sm_rm(x: float, y: float, phi: float) -> Lengths | None:  # 8.10
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho, theta = _polar(-eta, xi)
    if rho < 2.0:
        return None
    t, u = theta, 2.0 - rho
    v = _mod2pi(t + _HALF_PI - phi)
    return (t, -_HALF_PI, u, v) if t >= -_ZERO and u <= _ZERO and v <= _ZERO else None


def _lp_rm_s_lm_rp(x: float, y: float, phi: float) -> Lengths | None:  # 8.11
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho, _ = _polar(xi, eta)
    if rho < 2.0:
        return None
    u = 4.0 - math.sqrt(rho * rho - 4.0)
    if u > _ZERO:
        return None
    t = _mod2pi(math.atan2((4.0 - u) * xi - 2.0 * eta, -2.0 * xi + (u - 4.0) * eta))
    v = _mod2pi(t - phi)
    return (t, -_HALF_PI, u, -_HALF_PI, v) if t >= -_ZERO and v >= -_ZERO else None


Solver = Callable[[float, float, float], "Lengths | None"]

# (word, solver, whether the backwards symmetry yields new words): the backwards reading of LSL,
# LSR, LRLR and LRSLR is again one of the words the other symmetries produce.
_BASE_WORDS: tuple[tuple[Word, Solver, bool], ...] = (
    (("L", "S", "L"), _lp_sp_lp, False),
    (("L", "S", "R"), _lp_sp_rp, False),
    (("L", "R", "L"), _lp_rm_l, True),
    (("L", "R", "L", "R"), _lp_rup_lum_rm, False),
    (("L", "R", "L", "R"), _lp_rum_lum_rp, False),
    (("L", "R", "S", "L"), _lp_rm_sm_lm, True),
    (("L", "R", "S", "R"), _lp_rm_sm_rm, True),
    (("L", "R", "S", "L", "R"), _lp_rm_s_lm_rp, False),
)

_SWAP = {"L": "R", "R": "L", "S": "S"}


def _candidates(x: float, y: float, phi: float) -> Iterator[tuple[Word, Lengths]]:
    """Every closed-form solution (word, lengths in units of r) from the origin to (x, y, φ)."""
    cos_phi, sin_phi = math.cos(phi), math.sin(phi)
    xb, yb = x * cos_phi + y * sin_phi, x * sin_phi - y * cos_phi
    for word, solve, has_backwards in _BASE_WORDS:
        for backwards in (False, True) if has_backwards else (False,):
            bx, by = (xb, yb) if backwards else (x, y)
            for flip in (False, True):
                for reflect in (False, True):
                    sx = -bx if flip else bx
                    sy = -by if reflect else by
                    sphi = -phi if flip != reflect else phi
                    lengths = solve(sx, sy, sphi)
                    if lengths is None:
                        continue
                    kinds = tuple(_SWAP[k] for k in word) if reflect else word
                    if flip:
                        lengths = tuple(-s for s in lengths)
                    if backwards:
                        kinds, lengths = kinds[::-1], lengths[::-1]
                    yield kinds, lengths


Pose3 = tuple[float, float, float]


def _relative(start: Pose3, goal: Pose3, r: float) -> Pose3:
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    c, s = math.cos(start[2]), math.sin(start[2])
    return (c * dx + s * dy) / r, (-s * dx + c * dy) / r, goal[2] - start[2]


def reeds_shepp_paths(
    start: tuple[float, float, float], goal: tuple[float, float, float], radius_m: float
) -> list[ReedsSheppPath]:
    """All closed-form Reeds–Shepp candidates from start to goal (poses x, y, θ), shortest first.

    The search tries several of them, since the shortest one is often blocked by an obstacle
    while a slightly longer one is not.
    """
    x, y, phi = _relative(start, goal, radius_m)
    paths = {}
    for kinds, lengths in _candidates(x, y, phi):
        key = (kinds, tuple(round(s, 9) for s in lengths))
        paths[key] = ReedsSheppPath(kinds, tuple(s * radius_m for s in lengths), radius_m)
    return sorted(paths.values(), key=lambda p: p.length_m)


def reeds_shepp_length(
    start: tuple[float, float, float], goal: tuple[float, float, float], radius_m: float
) -> float:
    """Length (metres) of the shortest Reeds–Shepp path; a lower bound for any obstacle-free path."""
    x, y, phi = _relative(start, goal, radius_m)
    return _shortest(x, y, phi) * radius_m


def _shortest(x: float, y: float, phi: float) -> float:
    """min over `_candidates` of Σ |length| (units of r), without building their words: the sum
    does not depend on the letters or on the signs, and is taken in the candidate's own order."""
    cos_phi, sin_phi = math.cos(phi), math.sin(phi)
    xb, yb = x * cos_phi + y * sin_phi, x * sin_phi - y * cos_phi
    best = math.inf
    for _, solve, has_backwards in _BASE_WORDS:
        for backwards in (False, True) if has_backwards else (False,):
            bx, by = (xb, yb) if backwards else (x, y)
            for sx, sy, sphi in ((bx, by, phi), (bx, -by, -phi), (-bx, by, -phi), (-bx, -by, phi)):
                lengths = solve(sx, sy, sphi)
                if lengths is not None:
                    total = sum(abs(s) for s in (lengths[::-1] if backwards else lengths))
                    if total < best:
                        best = total
    return best


def end_pose(start: tuple[float, float, float], path: ReedsSheppPath) -> tuple[float, float, float]:
    """Exact integration of the path's arcs and straights from start."""
    x, y, th = start
    for kappa, s in path.pieces():
        x, y, th = advance(x, y, th, kappa, s)
    return x, y, th


def advance(x: float, y: float, th: float, kappa: float, s: float) -> tuple[float, float, float]:
    """Pose after driving signed length s (m) at constant signed curvature kappa (1/m)."""
    if abs(kappa) < 1e-12:
        return x + s * math.cos(th), y + s * math.sin(th), th
    th1 = th + kappa * s
    return x + (math.sin(th1) - math.sin(th)) / kappa, y - (math.cos(th1) - math.cos(th)) / kappa, th1
