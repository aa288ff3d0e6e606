"""The plan library on disk: solved static plans with the scene they solved, in one SQLite file.

Bounded (the least recently used entries go first), shared by processes (SQLite's own locking),
and never a reason to fail: a store that cannot be opened or read is ignored with a warning, and
a row that does not decode is skipped.
"""

from __future__ import annotations

import json
import sqlite3
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bomp_core.library.match import MatchConfig, adapted, end_shift_m, same_obstacles, scene_key, span_m, storable
from bomp_core.model.problem import PlanningProblem, Pose
from bomp_core.ocp.mesh import Mesh, Scheme
from bomp_core.ocp.nlp_store import cache_path
from bomp_core.ocp.trajectory import Trajectory

SCHEMA = """CREATE TABLE IF NOT EXISTS plans (
    id INTEGER PRIMARY KEY, scene TEXT NOT NULL, start TEXT NOT NULL, goal TEXT NOT NULL,
    obstacles TEXT NOT NULL, trajectory TEXT NOT NULL, t_final_s REAL NOT NULL, plan_s REAL NOT NULL,
    used REAL NOT NULL);
CREATE INDEX IF NOT EXISTS plans_scene ON plans (scene);"""
DEFAULT_MAX_ENTRIES = 2000
ENV_LIBRARY = "BOMP_PLAN_LIBRARY"


def default_library_path() -> Path:
    """$BOMP_PLAN_LIBRARY if set, else $XDG_CACHE_HOME/bomp/plans.sqlite (~/.cache/bomp/plans.sqlite)."""
    return cache_path(ENV_LIBRARY, "plans.sqlite")


@dataclass(frozen=True)
class LibraryHit:
    """A stored plan bent to the new problem's ends (`adapted`): a guess, nothing more."""

    entry_id: int
    guess: Trajectory
    end_shift_m: float  # start + goal, from the stored ones
    stored_t_final_s: float
    stored_plan_s: float  # how long the stored plan took to plan without the library
    stored_span_m: float  # the stored plan's start-to-goal distance


class PlanLibrary:
    def __init__(self, path: str | Path, max_entries: int = DEFAULT_MAX_ENTRIES,
                 match: MatchConfig = MatchConfig()) -> None:
        self.path = Path(path)
        self.max_entries = max_entries
        self.match = match
        self._db: sqlite3.Connection | None = None
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            db = sqlite3.connect(self.path, timeout=5.0)
            db.executescript(SCHEMA)
            self._db = db
        except (sqlite3.Error, OSError) as exc:
            warnings.warn(f"plan library {self.path} ignored: {exc}", RuntimeWarning, stacklevel=2)

    @property
    def usable(self) -> bool:
        return self._db is not None

    def __len__(self) -> int:
        rows = self._query("SELECT COUNT(*) FROM plans", ())
        return int(rows[0][0]) if rows else 0

    def lookup(self, problem: PlanningProblem) -> LibraryHit | None:
        """The closest stored plan that may start this problem, bent to its ends; None if none."""
        if not storable(problem):
            return None
        best: tuple[float, int, dict, Pose, Pose, float, float] | None = None
        for entry_id, start, goal, obstacles, trajectory, t_final, plan_s in self._query(
                "SELECT id, start, goal, obstacles, trajectory, t_final_s, plan_s FROM plans WHERE scene = ?",
                (scene_key(problem),)):
            try:
                s0, g0 = Pose(*json.loads(start)), Pose(*json.loads(goal))
                shift = end_shift_m(s0, g0, problem, self.match)
                if shift is None or (best is not None and shift >= best[0]):
                    continue
                stored = [np.array(o, dtype=float) for o in json.loads(obstacles)]
                if same_obstacles(stored, list(problem.obstacles), self.match.obstacle_tolerance_m):
                    best = (shift, entry_id, json.loads(trajectory), s0, g0, t_final, plan_s)
            except (ValueError, TypeError, KeyError) as exc:
                warnings.warn(f"plan library {self.path}: entry {entry_id} skipped ({exc})", RuntimeWarning, stacklevel=2)
        if best is None:
            return None
        shift, entry_id, doc, s0, g0, t_final, plan_s = best
        try:
            traj = _trajectory(doc)
        except (ValueError, TypeError, KeyError) as exc:
            warnings.warn(f"plan library {self.path}: entry {entry_id} skipped ({exc})", RuntimeWarning, stacklevel=2)
            return None
        self._execute("UPDATE plans SET used = ? WHERE id = ?", (time.time(), entry_id))
        return LibraryHit(entry_id, adapted(traj, s0, g0, problem), shift, t_final, plan_s, span_m(s0, g0))

    def add(self, problem: PlanningProblem, traj: Trajectory, plan_s: float) -> None:
        """Keep a validated plan (static problems from rest) and how long it took to plan; the
        least recently used go past the bound."""
        if not storable(problem):
            return
        row = (scene_key(problem), json.dumps(_pose(problem.start.pose)), json.dumps(_pose(problem.goal.pose)),
               json.dumps([o.tolist() for o in problem.obstacles]), json.dumps(_doc(traj)), traj.t_final_s, plan_s, time.time())
        self._execute("INSERT INTO plans (scene, start, goal, obstacles, trajectory, t_final_s, plan_s, used) "
                      "VALUES (?, ?, ?, ?, ?, ?, ?, ?)", row)
        self._execute("DELETE FROM plans WHERE id NOT IN (SELECT id FROM plans ORDER BY used DESC LIMIT ?)",
                      (self.max_entries,))

    def close(self) -> None:
        if self._db is not None:
            self._db.close()
            self._db = None

    def _query(self, sql: str, args: tuple) -> list[tuple]:
        if self._db is None:
            return []
        try:
            return self._db.execute(sql, args).fetchall()
        except sqlite3.Error as exc:
            self._fail(exc)
            return []

    def _execute(self, sql: str, args: tuple) -> None:
        if self._db is None:
            return
        try:
            with self._db:
                self._db.execute(sql, args)
        except sqlite3.Error as exc:
            self._fail(exc)

    def _fail(self, exc: sqlite3.Error) -> None:
        warnings.warn(f"plan library {self.path} ignored from now on: {exc}", RuntimeWarning, stacklevel=3)
        self.close()


def _pose(pose: Pose) -> list[float]:
    return [pose.x, pose.y, pose.theta]


def _doc(traj: Trajectory) -> dict:
    return {"state_names": list(traj.state_names), "control_names": list(traj.control_names),
            "states": traj.states.tolist(), "controls": traj.controls.tolist(), "t_final_s": traj.t_final_s,
            "breaks": list(traj.mesh.breaks), "nodes_per_segment": list(traj.mesh.nodes_per_segment),
            "scheme": traj.mesh.scheme.value}


def _trajectory(doc: dict) -> Trajectory:
    mesh = Mesh(tuple(doc["breaks"]), tuple(doc["nodes_per_segment"]), Scheme(doc["scheme"]))
    return Trajectory(tuple(doc["state_names"]), tuple(doc["control_names"]), np.array(doc["states"], dtype=float),
                      np.array(doc["controls"], dtype=float), float(doc["t_final_s"]), mesh)
