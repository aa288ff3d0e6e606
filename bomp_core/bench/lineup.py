"""The methods of one `bomp bench` run: one instance per method (each with its NLP cache, also on
disk with a store), all with the same IPOPT settings, started from the straight line (the paper's cases) or from the
planner's warm-start search (the hard set)."""

from __future__ import annotations

import time

from bomp_core.bench.methods import (
    BompMethod, Method, MjacMethod, SingleStageMethod, expand_method_names, line_guess, make_method,
)
from bomp_core.bench.methods.runner import MethodConfig, all_pairs
from bomp_core.ocp.nlp_store import NlpStore
from bomp_core.planner import DEFAULT_IPOPT, MeshChoice, PlannerConfig, StageKind, StageStats
from bomp_core.search.warmstart import search_guess


def _configs(max_solve_s: float | None, mesh: MeshChoice) -> tuple[MethodConfig, PlannerConfig]:
    """The peers' and BOMP's settings; mesh: BOMP's stage-2 transcription."""
    options = DEFAULT_IPOPT + ((("ipopt.max_wall_time", float(max_solve_s)),) if max_solve_s else ())
    config = MethodConfig(solver_options=DEFAULT_IPOPT, max_solve_s=max_solve_s, final_mesh=mesh)
    return config, PlannerConfig(solver_options=options, mesh=mesh)


def make_methods(names: tuple[str, ...], max_solve_s: float | None, mesh: MeshChoice = MeshChoice.HP,
                 store: NlpStore | None = None) -> dict[str, Method]:
    """The methods for scenario files: every one from the straight line."""
    config, planner = _configs(max_solve_s, mesh)
    return {n: make_method(n, config, planner, store) for n in names}


class SearchGuessSingleStage(SingleStageMethod):
    """A single-stage peer (OBCA, circles) started from the same warm-start search as BOMP, in the
    same local frame, falling back to the straight line where the search finds nothing; the
    search's time counts in T as it does in BOMP's."""

    def _run(self, local, stages: list[StageStats]):
        t = time.perf_counter()
        found = search_guess(local.problem, self.nodes)
        status = "found" if found else "no path (straight-line guess instead)"
        stages.append(StageStats("search", None, self.nodes, found[1].expansions if found else 0, status,
                                 time.perf_counter() - t, 0.0, 0, 0, StageKind.SEARCH))
        guess = found[0] if found else line_guess(local.problem, self.nodes)
        n_obs = len(local.problem.obstacles)
        return self._final_stage(local, self.formulation, self.nodes, guess, lambda taus: all_pairs(len(taus), n_obs),
                                 stages, None)


def make_warm_methods(names: tuple[str, ...], max_solve_s: float | None,
                      mesh: MeshChoice = MeshChoice.HP, store: NlpStore | None = None) -> dict[str, Method]:
    """The methods for the hard set: BOMP and MJAC's stage 1 with the planner's default warm start
    ("search"), OBCA and circles from the same search; AC keeps the straight line (its stages
    live in bomp_core.bench.methods and take no guess)."""
    config, planner = _configs(max_solve_s, mesh)
    methods: dict[str, Method] = {}
    for n in names:
        if n == "bomp":
            methods[n] = BompMethod(planner, store)
        elif n == "mjac":
            methods[n] = MjacMethod(config, planner, store)
        elif n == "ac":
            methods[n] = make_method(n, config, planner, store)
        else:
            peer = make_method(n, config, planner)
            methods[n] = SearchGuessSingleStage(peer.name, peer.formulation, peer.nodes, config, store)
    return methods


def split_method_names(spec: str, peer_names: tuple[str, ...]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """"bomp,obca15,search,ompl-bitstar" → (("bomp", "obca15"), ("search", "ompl-bitstar")): the
    collocation methods (expanded as `expand_method_names` does) and the third-party peers;
    unknown names raise ValueError."""
    items = [n.strip().lower() for n in spec.split(",") if n.strip()]
    peers = tuple(dict.fromkeys(n for n in items if n in peer_names))
    rest = ",".join(n for n in items if n not in peer_names)
    try:
        return (expand_method_names(rest) if rest else ()), peers
    except ValueError as exc:
        raise ValueError(f"{exc}, {', '.join(peer_names)}") from exc
