"""Eco-driving through fixed-time traffic lights.

A route's lights split its legs: a leg ends *at speed* at a light, and the passing time
there is one linear row of the NLP (:attr:`evplan.ocp.problem.TripNLP.crossing_rows`).
Which green window to pass each light in is the combinatorial part. It is solved by
enumeration with the NLP inside:

1. The reachable passing times of each light are bounded with a kinematic pass at the
   comfort accelerations (earliest) and the trip-time limit minus the fastest rest of
   the trip (latest); the green windows (shrunk by ``margin_s`` at both ends; amber
   counts as red) that overlap this range are the candidates.
2. Window sequences are the combinations of candidates in which each light can still be
   reached after the previous one (the fastest travel between them fits).
3. A best-first branch and bound (:func:`best_first_windows`, the default) searches
   them: a node bounds the passing times of some lights only, so its NLP optimum is a
   lower bound on every sequence below it; the node with the lowest bound is expanded
   (branching on the light its optimum passes farthest from green) until the lowest
   one passes every light on green, which is then the best sequence. The other search
   (``window_search="nearest"``) solves every sequence, or, beyond ``max_sequences``,
   those whose windows lie nearest the lights-blind optimum's passing times, and the
   lowest re-simulated SOC drop wins. Either way each sequence is the same NLP with the
   windows as bounds on the passing-time rows, warm-started, then re-simulated.

Stopping at red is inside this formulation: the NLP's speeds may reach zero, so a plan
can stand before a light and pass when its window opens.

Two baselines on the same route and trip time: a rule driver who drives at the limit
and stops at every light it meets on amber or red (:func:`stop_at_red_drive`), and the
lights-blind optimum forced to stop wherever it meets red (:func:`lights_blind_drive`).
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pandas as pd

from evplan.driving.rules import reference_drive, stop_at_red_drive
from evplan.errors import InputError
from evplan.io import to_json
from evplan.model.params import Vehicle
from evplan.model.simulate import SimulationResult, simulate
from evplan.ocp.audit import audit_route_drive
from evplan.ocp.problem import TripNLP
from evplan.ocp.result import DEFAULT_COMFORT, OcpResult, PlanResult, clean
from evplan.ocp.road import solve_route, trip_from_route
from evplan.ocp.strategy import solve_trip, solve_with_starts
from evplan.ocp.trip import Comfort, check_trip_time
from evplan.routes.route import Route
from evplan.routes.signals import crossings, red_light_stops, times_at
from evplan.validate import number

#: Margin kept from both ends of a green window [s] (arrive after green onset, leave
#: before amber: the SUMO GLOSA lesson, see docs/ocp_formulation.md).
DEFAULT_MARGIN_S = 1.0
#: Window sequences solved exhaustively up to this count; beyond it the nearest ones.
DEFAULT_MAX_SEQUENCES = 12
#: The most sequences one search may solve (each is an NLP solve; beyond this the search
#: would run for hours, and the nearest sequences hold the optimum: docs/ocp_formulation.md).
MAX_SEQUENCES = 200
#: At most this many partial window sequences are carried from one light to the next
#: (the nearest to the lights-blind optimum; see :func:`window_sequences`).
MAX_PARTIAL_SEQUENCES = 2000


def lights_blind_drive(
    vehicle: Vehicle,
    route: Route,
    trip_time_s: float,
    *,
    comfort: Comfort = DEFAULT_COMFORT,
    progress: Callable[[str], None] | None = None,
    solver: str = "ipopt",
) -> tuple[OcpResult, int]:
    """The eco-optimum that ignores the lights, and so must stop where it meets red.

    Plan the route as if every light were green; find the first light the plan passes
    on amber or red, make it a stop whose dwell is the wait until green (the trip time
    grows by that wait: the driver keeps the plan's pace), re-plan, and repeat until no
    light is met on red. Returns the last plan and the number of red-light stops.
    """
    extra: dict[float, float] = {}
    by_pos = {lt.position_m: lt for lt in route.lights}
    # dwells already tried at each red-light stop: the wait needed can flip between two
    # values (a longer dwell changes the pace so that the stop is reached in another part
    # of the red phase); a stop tried three times keeps the longest wait it needed and
    # accepts waiting beyond the green onset (the driver leaves a little late)
    tried: dict[float, list[float]] = {}
    res = None
    # the last solution and its stop positions: a re-plan that only changes dwells keeps
    # the drive's time budget (the limit grows by the dwells), so its optimum is the same
    # drive to round-off (measured: 5e-7 m/s) and is warm-started from the last one
    last: tuple[tuple[float, ...], object] | None = None
    for _ in range(3 * len(route.lights) + 2):
        stops = tuple(sorted([*route.stops, *extra.items()]))
        lights = tuple(lt for lt in route.lights if lt.position_m not in extra)
        trial = dataclasses.replace(route, stops=stops, lights=())
        limit = trip_time_s + sum(extra.values())
        at = tuple(x for x, _ in stops)
        warm = last[1] if last is not None and last[0] == at else None
        res, sol = _route_optimum(vehicle, trial, limit, comfort, progress, solver, warm)
        last = (at, sol) if sol is not None else None
        if not res.success:
            return res, len(extra)
        cyc = res.as_cycle()
        changed = False
        for x, dwell in list(extra.items()):  # wait from the arrival at rest to the green
            t_rest = times_at(cyc, x)[0]
            need = by_pos[x].next_green_s(t_rest) - t_rest
            settled = len(tried.get(x, ())) >= BLIND_TRIES
            if need <= dwell and (settled or dwell <= need + BLIND_WAIT_SLACK_S):
                continue  # leaves at green (or, settled, a little after)
            tried.setdefault(x, []).append(need)
            wait = max(tried[x]) if len(tried[x]) >= BLIND_TRIES else need
            extra[x], changed = wait + 0.5 * BLIND_WAIT_SLACK_S, True
        if changed:
            continue
        red = crossings(cyc, lights).query("~green")
        if red.empty:
            return res, len(extra)
        x = float(red["position_m"].iloc[0])
        t_x = float(red["passing_time_s"].iloc[0])
        extra[x] = by_pos[x].next_green_s(t_x) - t_x + 0.5 * BLIND_WAIT_SLACK_S
    return res, len(extra)  # not settled: the audit of the baseline says where it fails


#: The lights-blind driver waits at most this much beyond the green onset [s] (it leaves
#: just after green: a departure exactly at the onset is round-off away from red).
BLIND_WAIT_SLACK_S = 0.5
#: Dwell updates of one red-light stop before it keeps the longest wait it needed.
BLIND_TRIES = 3


def _route_optimum(vehicle, route, trip_time_s, comfort, progress, solver, warm=None):
    """The route's optimum without a baseline, and its solution (see :func:`solve_route`)."""
    trip, grade_fn = trip_from_route(route, trip_time_s)
    return solve_route(
        vehicle,
        route,
        trip,
        grade_fn,
        comfort=comfort,
        solver=solver,
        progress=progress,
        warm=warm,
    )


# ---------------------------------------------------------------- the window choice
def candidate_windows(
    route: Route,
    trip_time_s: float,
    *,
    comfort: Comfort = DEFAULT_COMFORT,
    margin_s: float = DEFAULT_MARGIN_S,
) -> tuple[list[list[tuple[float, float]]], np.ndarray]:
    """The green windows each light can be passed in, and the fastest arrival times.

    Earliest: the drive at the limit with the comfort bounds' acceleration and
    deceleration, stopping only at stop signs (optimistic: it ignores the motor's power,
    so no reachable window is left out). Latest: ``trip_time_s`` minus the fastest rest
    of the trip from that light.
    """
    fast = _fastest_drive(route, comfort)
    t_fast = times_at(fast, [lt.position_m for lt in route.lights])
    out = []
    for lt, t_early in zip(route.lights, t_fast, strict=True):
        t_late = trip_time_s - (fast.duration_s - t_early)
        out.append(lt.green_windows(t_early, t_late, margin_s))
    return out, t_fast


def _fastest_drive(route: Route, comfort: Comfort):
    """The drive at the limits with the comfort bounds' acceleration and deceleration,
    stopping only at stop signs (the lights ignored): no drive is faster."""
    return reference_drive(
        dataclasses.replace(route, lights=()),
        acceleration_mps2=comfort.max_acceleration_mps2,
        deceleration_mps2=comfort.max_deceleration_mps2,
    )


def fastest_on_green_s(
    route: Route, *, comfort: Comfort = DEFAULT_COMFORT, margin_s: float = DEFAULT_MARGIN_S
) -> float:
    """A lower bound on the trip time of a drive that passes every light on green [s].

    The drive of :func:`candidate_windows` (the limits, the comfort bounds' acceleration,
    stopping only at stop signs) passes each light at the earliest moment it can: when it
    arrives, or when the light's next green window (less the margins) opens; it cannot
    get from one light to the next faster than that drive, and an earlier passing never
    closes a later window. So no limit below the returned time has a green-window
    sequence (the vehicle's power may make it need more).
    """
    fast = _fastest_drive(route, comfort)
    if not route.lights:
        return float(fast.duration_s)
    t_fast = times_at(fast, [lt.position_m for lt in route.lights])
    t_pass = -math.inf
    for i, lt in enumerate(route.lights):
        arrive = t_fast[0] if i == 0 else t_pass + (t_fast[i] - t_fast[i - 1])
        # the windows from the arrival on: at most two cycles ahead hold the next one
        ahead = lt.green_windows(arrive, arrive + 2 * lt.cycle_s + 2 * margin_s, margin_s)
        if not ahead:
            return math.inf  # a light whose margins leave no green
        t_pass = max(arrive, ahead[0][0])
    return float(t_pass + (fast.duration_s - t_fast[-1]))


def window_sequences(
    windows: list[list[tuple[float, float]]],
    t_fast: np.ndarray,
    t_star: np.ndarray | None = None,
    *,
    keep: int | None = None,
) -> tuple[list[tuple[int, ...]], bool]:
    """Combinations of window indices (one per light) in which every light can still be
    reached after the previous one.

    Built light by light, pruned for reachability, in lexicographic order. With ``keep``
    (and the reference passing times ``t_star``), each light keeps its ``√keep`` (at least
    8) windows nearest ``t_star`` (``windows`` is trimmed in place, so the indices refer
    to the kept windows), and at most ``keep`` partial sequences survive each light, those
    nearest ``t_star`` (sum of squared distances): many lights or a long trip cannot blow
    the count up. Returns the sequences and whether anything was cut.
    """
    travel = np.diff(t_fast)
    cut = False
    if keep is not None and t_star is not None:  # per light, the windows nearest t*
        per_light = max(8, int(math.sqrt(keep)))
        for i, w in enumerate(windows):
            if len(w) > per_light:
                near = sorted(range(len(w)), key=lambda k: _distance_to(w[k], t_star[i]))
                windows[i] = [w[k] for k in sorted(near[:per_light])]
                cut = True
    # (sequence, earliest passing time at its last light, score)
    partial: list[tuple[tuple[int, ...], float, float]] = [((), -math.inf, 0.0)]
    for i, w in enumerate(windows):
        grown = []
        for seq, t_prev, score in partial:
            for k, (lo, hi) in enumerate(w):
                earliest = max(lo, t_prev + (travel[i - 1] if i else 0.0))
                if earliest <= hi:
                    d = _distance_to((lo, hi), t_star[i]) if t_star is not None else 0.0
                    grown.append(((*seq, k), earliest, score + d**2))
        if keep is not None and len(grown) > keep:
            grown = sorted(grown, key=lambda g: g[2])[:keep]
            grown.sort(key=lambda g: g[0])
            cut = True
        partial = grown
    return [seq for seq, _, _ in partial], cut


def _distance_to(window: tuple[float, float], t: float) -> float:
    lo, hi = window
    return max(lo - t, 0.0, t - hi)


@dataclass(frozen=True, eq=False)
class LightsResult(PlanResult):
    """Eco-driving through traffic lights: the optimum, the windows tried, baselines.

    Attributes
    ----------
    optimum : OcpResult
        The best plan that passes every light on green (``success`` False when no
        window sequence could be solved).
    windows : tuple of (float, float)
        The chosen green window of each light (margins applied) [s].
    candidates : pandas.DataFrame
        One row per window sequence solved: the window of each light, success,
        predicted and re-simulated SOC drop, iterations, solve time.
    method : str
        How the sequence was chosen (exhaustive, or the nearest ``max_sequences``).
    n_sequences : int
        Feasible window sequences in all (before any cut to ``max_sequences``).
    rule : SimulationResult
        The stop-at-red rule driver (:func:`stop_at_red_drive`), and ``rule_stops``.
    blind : OcpResult or None
        The lights-blind optimum forced to stop at red (:func:`lights_blind_drive`), and
        ``blind_stops``.
    """

    route: Route
    vehicle: Vehicle
    trip_time_limit_s: float
    optimum: OcpResult
    windows: tuple[tuple[float, float], ...]
    candidates: pd.DataFrame
    method: str
    n_sequences: int
    margin_s: float
    rule: SimulationResult
    rule_stops: int
    blind: OcpResult | None
    blind_stops: int
    #: the rules each baseline breaks (a baseline that breaks one is not quoted against)
    baseline_violations: dict = dataclasses.field(default_factory=dict)
    #: how the windows were chosen: "bound" (the branch and bound), "nearest"
    window_search: str = "bound"

    FILES: ClassVar[tuple[str, ...]] = (
        "profile.csv",
        "timeseries.csv",
        "comparison.csv",
        "crossings.csv",
        "windows.csv",
        "summary.json",
    )

    @property
    def success(self) -> bool:
        return self.optimum.success

    def __getattr__(self, name: str):
        """The optimum's figures (``simulation``, ``as_cycle()``, ``mismatch_percent``,
        ...): a lights plan answers what an :class:`OcpResult` answers."""
        if name.startswith("_") or name == "optimum":
            raise AttributeError(name)
        return getattr(self.optimum, name)

    @property
    def sequences_solved(self) -> int:
        """Window sequences solved with every light bounded (the branch and bound's
        relaxations, which leave some lights free, not counted)."""
        c = self.candidates
        return int(len(c) - (c["role"] == "relaxation").sum()) if "role" in c else len(c)

    def crossings(self) -> pd.DataFrame:
        """Every light as each drive passes it (``drive`` column: optimal, rule, blind)."""
        parts = []
        drives = [("optimal", self.optimum.simulation), ("stop_at_red", self.rule)]
        if self.blind is not None and self.blind.success:
            drives.append(("lights_blind", self.blind.simulation))
        for name, sim in drives:
            if sim is None:
                continue
            c = crossings(sim.cycle, self.route.lights)
            c.insert(0, "drive", name)
            parts.append(c)
        return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()

    def comparison(self) -> pd.DataFrame:
        """SOC drop, energy, trip time and red-light stops of the three drives, and the
        optimum's saving against each baseline [%]."""
        rows = {}
        opt_drop = self.optimum.resimulated_soc_drop if self.success else math.nan
        drives = [
            ("optimal", self.optimum.simulation, 0),
            ("stop_at_red", self.rule, self.rule_stops),
        ]
        if self.blind is not None and self.blind.success:
            drives.append(("lights_blind", self.blind.simulation, self.blind_stops))
        for name, sim, stops in drives:
            if sim is None:
                continue
            s = sim.summary
            if name == "optimal":
                stops = red_light_stops(sim.cycle, self.route.lights)
            rows[name] = {
                "trip_time_s": s["duration_s"],
                "soc_drop": s["soc_drop"],
                "energy_wh_per_km": s["energy_wh_per_km"],
                "red_light_stops": stops,
                "saving_of_optimal_percent": 100 * (s["soc_drop"] - opt_drop) / s["soc_drop"],
            }
        return pd.DataFrame(rows).T

    def summary(self) -> dict:
        """The JSON summary: the optimum's, plus windows, method, baselines, savings."""
        s = self.optimum.summary()
        comp = self.comparison()

        def fig(row, col):
            return float(comp.loc[row, col]) if row in comp.index else None

        s.update(
            {
                "mode": "route with traffic lights",
                "lights": [lt.label() for lt in self.route.lights],
                "margin_s": self.margin_s,
                "passing_time_bounds_s": [list(w) for w in self.windows],
                "window_choice": self.method,
                "window_search": self.window_search,
                "window_sequences_feasible": self.n_sequences,
                "window_sequences_solved": self.sequences_solved,
                "window_search_nlp_solves": len(self.candidates),
                "stop_at_red_soc_drop": fig("stop_at_red", "soc_drop"),
                "stop_at_red_trip_time_s": fig("stop_at_red", "trip_time_s"),
                "stop_at_red_stops": self.rule_stops,
                "saving_vs_stop_at_red_percent": fig("stop_at_red", "saving_of_optimal_percent"),
                "lights_blind_soc_drop": fig("lights_blind", "soc_drop"),
                "lights_blind_trip_time_s": fig("lights_blind", "trip_time_s"),
                "lights_blind_stops": self.blind_stops if self.blind is not None else None,
                "saving_vs_lights_blind_percent": fig("lights_blind", "saving_of_optimal_percent"),
                "optimal_red_light_stops": fig("optimal", "red_light_stops"),
            }
        )
        for name in ("stop_at_red", "lights_blind"):  # only against a baseline that obeys
            broken = list(self.baseline_violations.get(name, ()))
            s[f"{name}_violations"] = broken
            if broken or not self.success:
                s[f"saving_vs_{name}_percent"] = None
        if not self.success:  # what was tried, since no windows.csv is written
            s["window_sequences_tried"] = self.candidates.to_dict(orient="records")
        return clean(s)

    def files(self) -> dict[str, str]:
        """On success the optimum's profile and time series, ``comparison.csv``,
        ``crossings.csv``, ``windows.csv`` (every sequence tried) and ``summary.json``; a
        failed plan writes only ``summary.json`` (the sequences tried are in it)."""
        out = {}
        if self.success:
            out.update(self.optimum.files())
            out["comparison.csv"] = self.comparison().to_csv()
            out["crossings.csv"] = self.crossings().to_csv(index=False)
            out["windows.csv"] = self.candidates.to_csv(index=False)
        out["summary.json"] = to_json(self.summary())
        return out

    def report(self) -> str:
        """The windows chosen, the optimum and the two baselines, for the console."""
        s = self.summary()
        route = self.route
        lines = [f"{route.name}: {len(route.lights)} lights, {self.method}"]
        if self.success:
            passing = self.crossings().query("drive == 'optimal'")["passing_time_s"]
            for lt, t in zip(route.lights, passing, strict=True):
                lo, hi = lt.green_at(t)
                lines.append(f"  {lt.label()}: passed at {t:.1f} s, green {lo:.0f}-{hi:.0f} s")
            lines.append(
                f"  SOC drop {s['soc_drop'] * 100:.4f} %-pt in {s['duration_s']:.0f} s "
                f"(predicted {s['predicted_soc_drop'] * 100:.4f})"
            )
        else:
            lines.append(f"  {self.optimum.message}")
        lines.append(
            f"  rule driver (stops at red): {s['stop_at_red_soc_drop'] * 100:.4f} %-pt in "
            f"{s['stop_at_red_trip_time_s']:.0f} s, {s['stop_at_red_stops']} red-light stops"
            + _saving_text(s, "stop_at_red")
        )
        if s["lights_blind_soc_drop"] is not None:
            lines.append(
                f"  lights-blind optimum: {s['lights_blind_soc_drop'] * 100:.4f} %-pt in "
                f"{s['lights_blind_trip_time_s']:.0f} s, {s['lights_blind_stops']} red-light "
                "stops" + _saving_text(s, "lights_blind")
            )
        return "\n".join(lines)


def _saving_text(s: dict, name: str) -> str:
    """``; the optimum saves x %`` against a baseline that obeys every rule, else why not."""
    if s[f"{name}_violations"]:
        return "; no saving quoted: it breaks " + "; ".join(s[f"{name}_violations"])
    saving = s[f"saving_vs_{name}_percent"]
    if saving is None:
        return ""
    return f"; the optimum saves {round(saving, 1) + 0.0:.1f} %"  # no "-0.0"


#: Files :meth:`LightsResult.write` may write.
LIGHTS_FILES: tuple[str, ...] = LightsResult.FILES


def optimize_lights(
    vehicle: Vehicle,
    route: Route,
    trip_time_s: float,
    *,
    comfort: Comfort = DEFAULT_COMFORT,
    margin_s: float = DEFAULT_MARGIN_S,
    max_sequences: int = DEFAULT_MAX_SEQUENCES,
    baselines: bool = True,
    progress: Callable[[str], None] | None = None,
    window_search: str = "bound",
    solver: str = "ipopt",
) -> LightsResult:
    """The eco-optimal drive of a route that passes every traffic light on green.

    Parameters
    ----------
    vehicle : Vehicle
    route : Route
        With ``lights`` (a route without lights is solved as a plain route).
    trip_time_s : float
        Trip-time limit [s].
    comfort : Comfort
    margin_s : float
        Kept from both ends of every green window [s].
    max_sequences : int
        Solve every feasible window sequence up to this count, else the nearest ones
        to the lights-blind optimum's passing times (see the module docstring).
    baselines : bool
        Also compute the two baselines (the lights-blind one costs a few NLP solves).
    progress : callable, optional
        Called with a short line per sequence and while IPOPT iterates.
    window_search : {"bound", "nearest"}
        How the window sequence is chosen: ``"bound"`` (default), the best-first branch
        and bound of :func:`best_first_windows` (it hands over to the nearest
        ``max_sequences`` after :data:`MAX_SEARCH_SOLVES` solves without a proven
        optimum); ``"nearest"``, every feasible sequence up to ``max_sequences``, else the
        ``max_sequences`` nearest the lights-blind optimum's passing times.
    solver : {"ipopt", "fatrop"}
        The NLP solver of every solve (see :func:`evplan.ocp.problem.check_solver`).
    """
    if window_search not in SEARCHES:
        raise InputError(
            f"must be one of {', '.join(SEARCHES)}, got {window_search!r}", source="window_search"
        )
    check_trip_time(trip_time_s)
    number(margin_s, "margin_s", lo=0.0, hi=60.0, hi_open=True, unit="s")
    number(max_sequences, "max_sequences", lo=1, hi=MAX_SEQUENCES, integer=True)
    say = progress or (lambda _m: None)
    trip, grade_fn = trip_from_route(route, trip_time_s)
    nlp = TripNLP(vehicle, trip, comfort, solver=solver)
    say(f"lights-blind optimum ({len(route.lights)} lights ignored)")
    blind_plan, blind_sol = solve_route(
        vehicle, route, trip, grade_fn, comfort=comfort, solver=solver, progress=progress, nlp=nlp
    )
    rule_cycle, rule_stops = stop_at_red_drive(route, grade_fn=grade_fn)
    rule = simulate(vehicle, rule_cycle)
    t_star = None
    if blind_plan.success:
        t_star = crossings(blind_plan.as_cycle(), route.lights)["passing_time_s"].to_numpy()
    rows, best, best_w, method, n_all = [], None, (), "", 0
    used_search = window_search

    def solve_sequence(w, warm) -> tuple[OcpResult, bool]:
        """One full window sequence solved (warm), re-simulated and checked at every
        light: the plan and whether it passes every light on green."""
        res, _, _ = solve_trip(
            vehicle,
            trip,
            mode="route",
            comfort=comfort,
            solver=solver,
            nlp=nlp,
            grade_fn=grade_fn,
            warm=warm,
            windows=w,
            progress=progress,
            baseline=rule,
        )
        return res, res.success and _passes_on_green(res, route.lights)

    if blind_plan.failure == "infeasible":  # no drive fits at all, lights or none
        method = "none solved: " + blind_plan.message
    elif window_search == "bound":
        best, best_w, method, n_all = _bound_search(
            nlp,
            route,
            trip_time_s,
            comfort,
            margin_s,
            solve_sequence,
            blind_sol,
            rows,
            progress,
        )
    if best is None and not method.startswith("none"):
        used_search = "nearest"
        windows, seqs, n_all, nearest = _choose_sequences(
            route, trip_time_s, comfort, margin_s, max_sequences, t_star
        )
        method = nearest if not method else f"{method}; then {nearest}"
        for j, q in enumerate(seqs):
            w = [windows[i][k] for i, k in enumerate(q)]
            say(
                f"window sequence {j + 1}/{len(seqs)}: "
                + ", ".join(f"{a:.0f}-{b:.0f} s" for a, b in w)
            )
            res, ok = solve_sequence(w, blind_sol)
            rows.append(_sequence_row(w, res, ok) | {"role": "sequence"})
            if ok and (best is None or res.resimulated_soc_drop < best.resimulated_soc_drop):
                best, best_w = res, tuple(w)
        seqs_tried = len(seqs)
    else:
        seqs_tried = sum(1 for r in rows if r.get("role") != "relaxation")
    if best is None and blind_plan.failure == "infeasible":
        best = blind_plan
    if best is None:
        kind = "infeasible" if not n_all else "stalled"
        why = f"none of the {seqs_tried} window sequences tried could be solved"
        if not n_all:
            t_green = fastest_on_green_s(route, comfort=comfort, margin_s=margin_s)
            why = (
                "no green window sequence fits the trip-time limit: passing every light on "
                f"green takes at least {math.ceil(t_green):.0f} s (at the comfort bounds' "
                "acceleration and the speed limits, waiting for green where needed; the "
                f"vehicle may need more); give a limit of at least that (asked for "
                f"{trip_time_s:g} s)"
            )
        best = dataclasses.replace(
            blind_plan,
            success=False,
            message=f"{kind}: {why}",
            failure=kind,
            profile=None,
            simulation=None,
        )
    blind, blind_stops = None, 0
    if baselines:
        say("baseline: the lights-blind optimum, stopping where it meets red")
        blind, blind_stops = lights_blind_drive(
            vehicle, route, trip_time_s, comfort=comfort, solver=solver
        )
    best = dataclasses.replace(
        best, baseline=rule, initial_guess=best.initial_guess + "; " + method, name=route.name
    )
    broken = {"stop_at_red": tuple(audit_route_drive(rule, route, margin_s=0.0))}
    if blind is not None and blind.success:
        broken["lights_blind"] = tuple(audit_route_drive(blind.simulation, route, margin_s=0.0))
    return LightsResult(
        route=route,
        vehicle=vehicle,
        trip_time_limit_s=float(trip_time_s),
        optimum=best,
        windows=best_w,
        candidates=_candidates_table(rows, len(route.lights), best_w),
        method=method,
        n_sequences=n_all,
        margin_s=margin_s,
        rule=rule,
        rule_stops=rule_stops,
        blind=blind,
        blind_stops=blind_stops,
        baseline_violations=broken,
        window_search=used_search,
    )


#: The most NLP solves of the window search (:func:`best_first_windows`); beyond it the
#: search hands over to the nearest sequences (:data:`DEFAULT_MAX_SEQUENCES` of them).
MAX_SEARCH_SOLVES = 120
#: Attempts of :func:`evplan.ocp.strategy.solve_with_starts` per node of the search (the
#: warm start from the parent node and the first cold start).
NODE_ATTEMPTS = 2
#: The warm start's iteration cap at a node (measured: the warm starts that converge take
#: 8-62 iterations on three_lights and the red waves; one that does not is cut short).
NODE_WARM_MAX_ITER = 80
#: The window searches :func:`optimize_lights` offers.
SEARCHES = ("bound", "nearest")


def _reachable(fixed, windows, travel) -> bool:
    """Whether the lights with a window (``fixed[i]``: index into ``windows[i]``, or None)
    can all be passed in them in order: the earliest passing times, pushed light by light
    by the fastest travel between lights, stay within the windows (difference bounds
    ``t_{i+1} − t_i ≥ travel_i``: this forward pass is exact)."""
    earliest = -math.inf
    for i, k in enumerate(fixed):
        if i:
            earliest += travel[i - 1]
        if k is not None:
            lo, hi = windows[i][k]
            earliest = max(earliest, lo)
            if earliest > hi:
                return False
    return True


def best_first_windows(
    nlp: TripNLP,
    trip_time_s: float,
    windows: list[list[tuple[float, float]]],
    t_fast: np.ndarray,
    root,
    *,
    max_solves: int = MAX_SEARCH_SOLVES,
    progress: Callable[[str], None] | None = None,
    rows: list | None = None,
):
    """Best-first branch and bound over the green windows; yields candidate optima.

    A node fixes the window of some lights and leaves the others free: its NLP (the same
    trip NLP, only the fixed lights' passing-time rows bounded) is a *relaxation* of every
    window sequence below it, so its optimum is a lower bound on theirs. The root is the
    lights-blind NLP, solved first warm from ``root`` (the lights-blind optimum, or None).
    The open node with the lowest bound is taken next:

    * if its optimum passes every free light inside one of that light's windows, it is
      feasible for that sequence and no open node can do better: it is yielded, as
      ``(solution, window index per light)``; the caller re-simulates it and either keeps
      it or asks for the next;
    * else the free light its optimum passes farthest from a window is branched on: one
      child per window of that light that keeps the fixed lights reachable
      (:func:`_reachable`), solved lazily (a child waits in the queue with its parent's
      bound and is solved, warm-started from the parent, when it comes first).

    So the search cannot miss the best sequence as a nearest-first cut can (up to the
    local optimality of each NLP solve), and it solves few NLPs where the lights-blind
    optimum passes most lights on green. ``rows`` (a list) receives one dict per NLP
    solve. Stops (returns) when the queue is empty or after ``max_solves`` solves; then
    ``rows[-1]["role"]`` is ``"stopped"`` when the cap ended it.
    """
    rows = [] if rows is None else rows
    n = len(windows)
    travel = np.diff(t_fast)
    say = progress or (lambda _m: None)
    tick = itertools.count()
    # (bound, tie, fixed window per light, solution (solved) or the parent's, solved?)
    # the root: solved first on this NLP (warm from the lights-blind optimum, which may
    # have been polished on another smoothing: its value is no bound here)
    heap = [(-math.inf, next(tick), (None,) * n, root, False)]
    solves = 0
    while heap:
        bound, _, fixed, sol, solved = heapq.heappop(heap)
        if not solved:
            if solves >= max_solves:
                rows.append({"role": "stopped"})
                return
            solves += 1
            w = [
                windows[i][k] if k is not None else (-math.inf, math.inf)
                for i, k in enumerate(fixed)
            ]
            say(f"window search, solve {solves}: " + _fixed_text(w))
            # warm from the parent, then one cold start: a node that neither solves is
            # left out (counted in the method's words), so one hard node costs seconds
            child, _ = solve_with_starts(
                nlp,
                trip_time_s,
                warm=sol,
                windows=w,
                max_attempts=NODE_ATTEMPTS,
                warm_max_iter=NODE_WARM_MAX_ITER,
            )
            rows.append(_search_row(w, child, "relaxation"))
            if child.success:
                heapq.heappush(heap, (child.objective, next(tick), fixed, child, True))
            continue
        t_pass = sol.time_s[nlp.crossing_samples]
        full, worst, branch = list(fixed), 0.0, None
        for i, k in enumerate(fixed):
            if k is not None:
                continue
            inside = [j for j, (lo, hi) in enumerate(windows[i]) if lo <= t_pass[i] <= hi]
            if inside:
                full[i] = inside[0]
                continue
            gap = min((_distance_to(wi, t_pass[i]) for wi in windows[i]), default=math.inf)
            if gap > worst:
                worst, branch = gap, i
        if branch is None:
            yield sol, tuple(full)
            continue
        for k in range(len(windows[branch])):
            child_fixed = (*fixed[:branch], k, *fixed[branch + 1 :])
            if _reachable(child_fixed, windows, travel):
                heapq.heappush(heap, (bound, next(tick), child_fixed, sol, False))


def _fixed_text(w) -> str:
    return ", ".join("free" if math.isinf(a) else f"{a:.0f}-{b:.0f} s" for a, b in w)


def _search_row(windows, sol, role: str) -> dict:
    """One row of ``windows.csv`` for an NLP solve of the search (no re-simulation)."""
    row = {
        f"window_{i + 1}_s": "free" if math.isinf(a) else f"{a:.2f}-{b:.2f}"
        for i, (a, b) in enumerate(windows)
    }
    row.update(
        {
            "role": role,
            "success": bool(sol.success),
            "status": sol.status,
            "predicted_soc_drop": sol.predicted_soc_drop if sol.success else math.nan,
            "search_soc_drop": sol.predicted_soc_drop if sol.success else math.nan,
            "soc_drop": math.nan,
            "iterations": sol.iterations,
            "solve_time_s": sol.solve_time_s,
        }
    )
    return row


def _bound_search(nlp, route, trip_time_s, comfort, margin_s, solve_sequence, root, rows, progress):
    """:func:`best_first_windows` from the lights-blind optimum ``root``; each optimum it
    yields is solved with its windows by ``solve_sequence`` (warm: no iterations to speak
    of), and the first that passes every light on green is the plan. Returns the
    plan (None when the search ended without one), its windows, the method in words and
    the number of feasible sequences."""
    windows, t_fast = candidate_windows(route, trip_time_s, comfort=comfort, margin_s=margin_s)
    seqs, cut = window_sequences([list(w) for w in windows], t_fast)  # only to count them
    n_all = len(seqs)
    of = f"more than {MAX_PARTIAL_SEQUENCES}" if cut else f"{n_all}"
    if not n_all:
        return None, (), "none solved: no green window sequence fits", 0
    for sol, full in best_first_windows(
        nlp, trip_time_s, windows, t_fast, root, progress=progress, rows=rows
    ):
        w = [windows[i][k] for i, k in enumerate(full)]
        res, ok = solve_sequence(w, sol)
        rows.append(
            _sequence_row(w, res, ok)
            | {"role": "optimum" if ok else "rejected", "search_soc_drop": sol.predicted_soc_drop}
        )
        if ok:
            relaxed = [r for r in rows if r.get("role") == "relaxation"]
            failed = sum(1 for r in relaxed if not r["success"])
            head = "best-first branch and bound over the green windows: "
            if not relaxed:
                method = head + (
                    f"the lights-blind optimum passes every light on green, so it is the best "
                    f"of {of} feasible window sequences (no search needed)"
                )
            elif failed:
                method = head + (
                    f"the best of {of} feasible window sequences after {len(relaxed)} relaxed "
                    f"NLP solves, not proved: {failed} of them found no solution and were "
                    "left out"
                )
            else:
                method = head + (
                    f"{len(relaxed)} relaxed NLP solves proved this the best of {of} feasible "
                    "window sequences"
                )
            return res, tuple(w), method, n_all
    solves = sum(1 for r in rows if r.get("role") == "relaxation")
    stopped = bool(rows) and rows[-1].get("role") == "stopped"
    if stopped:
        rows.pop()
    why = f"stopped at {solves} NLP solves" if stopped else "found no plan"
    return None, (), f"the branch and bound over the green windows {why}", n_all


def _choose_sequences(route, trip_time_s, comfort, margin_s, max_sequences, t_star):
    """The window sequences to solve: every feasible one up to ``max_sequences``, else
    those nearest ``t_star`` (the lights-blind optimum's passing times, or the fastest
    drive's); returns the windows per light, the sequences, how many were feasible and how
    they were chosen (in words)."""
    windows, t_fast = candidate_windows(route, trip_time_s, comfort=comfort, margin_s=margin_s)
    t_star = t_fast if t_star is None else t_star
    seqs, cut = window_sequences(windows, t_fast, t_star, keep=MAX_PARTIAL_SEQUENCES)
    n_all = len(seqs)
    if n_all <= max_sequences and not cut:
        return windows, seqs, n_all, f"all {n_all} feasible window sequences solved (exhaustive)"

    def distance(q):
        return sum(_distance_to(windows[i][k], t_star[i]) ** 2 for i, k in enumerate(q))

    seqs = sorted(seqs, key=distance)[:max_sequences]
    of = f"more than {MAX_PARTIAL_SEQUENCES}" if cut else f"{n_all}"
    method = (
        f"the {len(seqs)} of {of} feasible window sequences nearest the lights-blind "
        "optimum's passing times, each solved"
    )
    return windows, seqs, n_all, method


#: The columns of ``windows.csv`` after the windows, in order.
CANDIDATE_COLUMNS = (
    "role",
    "success",
    "status",
    "predicted_soc_drop",
    "search_soc_drop",
    "soc_drop",
    "iterations",
    "solve_time_s",
)


def _candidates_table(rows: list[dict], n_lights: int, chosen) -> pd.DataFrame:
    """The solves as ``windows.csv`` has them: one window column per light, then
    :data:`CANDIDATE_COLUMNS`; the chosen sequence's row has the role ``optimum``."""
    cols = [f"window_{i + 1}_s" for i in range(n_lights)] + list(CANDIDATE_COLUMNS)
    table = pd.DataFrame(rows).reindex(columns=cols)
    if chosen and len(table):
        text = [f"{a:.2f}-{b:.2f}" for a, b in chosen]
        same = (table[cols[:n_lights]] == text).all(axis=1) & (table["role"] != "relaxation")
        table.loc[same & table["success"].astype(bool), "role"] = "optimum"
    return table


def _sequence_row(windows, res: OcpResult, ok: bool) -> dict:
    """One row of ``windows.csv``: the windows, and how the solve went."""
    row = {f"window_{i + 1}_s": f"{a:.2f}-{b:.2f}" for i, (a, b) in enumerate(windows)}
    row.update(
        {
            "success": ok,
            "status": res.status if res.success else res.message or res.status,
            "predicted_soc_drop": res.predicted_soc_drop if res.success else math.nan,
            "soc_drop": res.resimulated_soc_drop if res.success else math.nan,
            "iterations": res.iterations,
            "solve_time_s": res.solve_time_s,
        }
    )
    return row


def _passes_on_green(res: OcpResult, lights) -> bool:
    """The re-simulated drive passes every light while it is green (the check)."""
    c = crossings(res.as_cycle(), lights)
    return bool(c["green"].all()) if len(c) else True


__all__ = [
    "LightsResult",
    "candidate_windows",
    "crossings",
    "fastest_on_green_s",
    "lights_blind_drive",
    "optimize_lights",
    "stop_at_red_drive",
    "window_sequences",
]
