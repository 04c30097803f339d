"""Design optimization over study parameters (``optimize.json``).

A design is the study at its variables' values (any sweepable dotted path: robot parameters,
the torque limit, controller weights, motor choices...). Its cases run through the ordinary case
pipeline (:mod:`workbench.study.points`), so every design is judged exactly as a sweep point
would be. The optimizers are gradient-free and global:

``differential_evolution``
    scipy's, for one objective: a Latin-hypercube initial population of ``population`` designs
    (seeded), ``generations`` generations of ``best1bin`` with the population evaluated as one
    batch (``vectorized``), no local polish (the criteria are not smooth). Constraints by
    Lampinen's feasibility rules (scipy's ``constraints``); choice variables as integers
    (``integrality``).
``nsga2``
    pymoo's NSGA-II, for one or more objectives: ``population`` designs for ``generations`` + 1
    generations, constraints by its feasibility-first ranking; a choice variable is a continuous
    index rounded to the nearest choice.

Constraints are violations ≥ 0 (0: satisfied): an ``upright`` or ``meets_requirements``
criterion's is the fraction of the controller's runs that miss it, ``linear_stable``'s is 1 plus
the unstable pole's real part; a bound's is the distance past it relative to max(|bound|, 1).
A design whose objective has no value (NaN: a failed case, a metric a fall does not define) is
infeasible. The results are taken from the record of every evaluation, not from the optimizer's
last population: the best feasible design (one objective) or the non-dominated feasible designs
(several; ``chosen`` is the member nearest the ideal point with every objective scaled to [0, 1]
over the set). The best design(s) are then re-run through the case pipeline, their runs
simulated and their limits searched again (``verification``; the designs themselves are a
deterministic function of the design and may come from the process's memo).

Each optimizer is deterministic for its seed and the evaluations are, so a run replayed after a
kill meets its earlier evaluations in the points folder and ends with the same document.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from workbench.study.limits import find_limit
from workbench.study.points import PointEvaluator, PointResult, point_key
from workbench.study.schema import ConstraintSpec, OptimizeSpec, QuantitySpec, StudyConfig

__all__ = ["Evaluation", "DesignSpace", "run_optimize", "pareto_mask", "compromise"]

# Objective value standing for "no value" inside the optimizers (such designs are infeasible).
_NO_VALUE = 1e30
_VERIFY_MAX = 10


@dataclass(frozen=True)
class DesignSpace:
    """The variables of an ``optimize`` section as optimizer coordinates.

    A range variable is its own coordinate; a choice variable is the index of its choice.
    """

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    choices: tuple[tuple[float, ...] | None, ...]

    @classmethod
    def of(cls, spec: OptimizeSpec) -> "DesignSpace":
        names, lower, upper, choices = [], [], [], []
        for path, variable in spec.variables.items():
            names.append(path)
            if variable.range is not None:
                lower.append(variable.range[0])
                upper.append(variable.range[1])
                choices.append(None)
            else:
                lower.append(0.0)
                upper.append(float(len(variable.choices) - 1))
                choices.append(tuple(variable.choices))
        return cls(tuple(names), np.array(lower, float), np.array(upper, float), tuple(choices))

    @property
    def integrality(self) -> np.ndarray:
        """Which coordinates are choice indices."""
        return np.array([c is not None for c in self.choices])

    def point(self, z: np.ndarray) -> dict[str, float]:
        """The design (dotted path → value) at coordinates ``z``."""
        out = {}
        for name, value, options, lo, hi in zip(self.names, z, self.choices, self.lower,
                                                self.upper):
            if options is None:
                out[name] = float(min(max(value, lo), hi))
            else:
                out[name] = float(options[int(min(max(round(float(value)), 0), len(options) - 1))])
        return out


@dataclass(frozen=True)
class Evaluation:
    """One design the optimizer asked for (the first time it asked).

    Attributes
    ----------
    index : int
        Order of first request.
    batch : int
        The optimizer's request it was first asked for in (NSGA-II asks once per generation;
        scipy's differential evolution twice, the constraints and then the objective of the
        feasible trials).
    point : dict of str to float
    objectives : list of float
        In the objectives' own sense (not negated); NaN: no value.
    violations : list of float
        One per constraint (0: satisfied).
    error : str
        Why the design could not be evaluated ("" when it could).
    """

    index: int
    batch: int
    point: dict[str, float]
    objectives: list[float]
    violations: list[float]
    error: str = ""

    @property
    def feasible(self) -> bool:
        """Every constraint satisfied and every objective has a value."""
        return (not self.error and all(v == 0 for v in self.violations)
                and all(math.isfinite(f) for f in self.objectives))

    def record(self) -> dict:
        """As written in ``optimize.json``."""
        return {"index": self.index, "batch": self.batch, "point": dict(self.point),
                "objectives": list(self.objectives), "violations": list(self.violations),
                "feasible": self.feasible, "error": self.error}


def _criterion_violation(result: PointResult, spec: ConstraintSpec) -> float:
    if spec.criterion != "linear_stable":
        # The share of runs that miss it: graded, so that the feasibility rules can rank
        # designs (one pass over the runs; ``holds`` is "none missed").
        missed = None if result.error else result.run_misses(spec.criterion, spec.controller)
        if missed is None:
            return 1.0  # a criterion that cannot be judged cannot be met
        return float(np.count_nonzero(missed)) / len(missed)
    holds = result.holds(spec.criterion, spec.controller)
    if holds:
        return 0.0
    if holds is None:
        return 1.0
    poles = result.select(spec.controller)["cl_max_real_pole"]
    return 1.0 if not np.all(np.isfinite(poles)) else float(1.0 + max(np.max(poles), 0.0))


def _bound_violation(value: float, spec: ConstraintSpec) -> float:
    if not math.isfinite(value):
        return 1.0
    out = 0.0
    if spec.max is not None and value > spec.max:
        out += (value - spec.max) / max(abs(spec.max), 1.0)
    if spec.min is not None and value < spec.min:
        out += (spec.min - value) / max(abs(spec.min), 1.0)
    return out


@dataclass
class _Problem:
    """The optimization problem over the study: batches of coordinates → objectives and
    violations, each design evaluated once (by its point)."""

    config: StudyConfig
    evaluator: PointEvaluator
    space: DesignSpace
    progress: object = None
    evaluations: list[Evaluation] = field(default_factory=list)
    _by_point: dict[str, Evaluation] = field(default_factory=dict)
    _limits: dict[tuple[str, int, str], float] = field(default_factory=dict)
    batches: int = 0

    @property
    def spec(self) -> OptimizeSpec:
        return self.config.optimize

    def limit_value(self, result: PointResult, quantity: QuantitySpec) -> float:
        """A ``limit`` quantity: the study's limit searched again at the design (first
        crossing; NaN when the criterion holds or fails over the whole range)."""
        controller = quantity.controller or next(iter(self.config.controllers))
        key = (point_key(result.point), quantity.limit, controller)
        if key not in self._limits:
            if result.config is None:
                self._limits[key] = math.nan
            else:
                record = find_limit(result.config, self.config.limits[quantity.limit], controller)
                value = record.get("value")
                self._limits[key] = math.nan if value is None else float(value)
        return self._limits[key]

    def quantity(self, result: PointResult, quantity: QuantitySpec) -> float:
        if quantity.limit is not None:
            return self.limit_value(result, quantity)
        return result.value(quantity)

    def judge(self, result: PointResult) -> tuple[list[float], list[float]]:
        """(objective values in their own sense, constraint violations) of an evaluated design."""
        objectives = [self.quantity(result, q) for q in self.spec.objectives]
        violations = []
        for c in self.spec.constraints:
            if c.criterion is not None:
                violations.append(_criterion_violation(result, c))
            else:
                violations.append(_bound_violation(self.quantity(result, c), c))
        return objectives, violations

    def evaluate(self, coordinates: np.ndarray) -> list[Evaluation]:
        """The evaluations of a batch of coordinates (rows), new designs run as one batch."""
        points = [self.space.point(z) for z in np.atleast_2d(coordinates)]
        new, seen = [], set()
        for point in points:
            key = point_key(point)
            if key not in self._by_point and key not in seen:
                seen.add(key)
                new.append(point)
        if new:
            for point, result in zip(new, self.evaluator.evaluate(new)):
                objectives, violations = self.judge(result)
                evaluation = Evaluation(len(self.evaluations), self.batches, point, objectives,
                                        violations, result.error)
                self.evaluations.append(evaluation)
                self._by_point[point_key(point)] = evaluation
            if self.progress is not None:
                self.progress(len(new))
        self.batches += 1
        return [self._by_point[point_key(p)] for p in points]

    def minimization(self, evaluations: list[Evaluation]) -> tuple[np.ndarray, np.ndarray]:
        """(F, G): objectives to minimize (maximized ones negated; no value → a huge number)
        and violations, one row per evaluation."""
        signs = np.array([1.0 if q.sense == "minimize" else -1.0 for q in self.spec.objectives])
        if not evaluations:  # scipy asks for no designs when none of a batch is feasible
            return (np.zeros((0, len(signs))), np.zeros((0, len(self.spec.constraints) + 1)))
        f = np.array([e.objectives for e in evaluations], float) * signs
        f[~np.isfinite(f)] = _NO_VALUE
        g = np.array([e.violations + [0.0 if (math.isfinite(sum(e.objectives)) and not e.error)
                                      else 1.0] for e in evaluations], float)
        return f, g


def pareto_mask(f: np.ndarray) -> np.ndarray:
    """Rows of ``f`` (to minimize) that no other row dominates (≤ in all, < in one); of equal
    rows only the first is kept."""
    n = f.shape[0]
    keep = np.ones(n, bool)
    for i in range(n):
        if not keep[i]:
            continue
        dominated = np.all(f <= f[i], axis=1) & np.any(f < f[i], axis=1)
        equal_before = np.all(f == f[i], axis=1) & (np.arange(n) < i)
        if dominated.any() or equal_before.any():
            keep[i] = False
    return keep


def compromise(f: np.ndarray) -> int:
    """The row of a Pareto set (to minimize) nearest the ideal point, every objective scaled to
    [0, 1] over the set (a constant objective counts as 0)."""
    lo, hi = f.min(axis=0), f.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    return int(np.argmin(np.linalg.norm((f - lo) / span, axis=1)))


def _initial_population(space: DesignSpace, size: int, seed: int) -> np.ndarray:
    from scipy.stats import qmc  # here, not at import: scipy.stats takes half a second

    unit = qmc.LatinHypercube(d=len(space.names), seed=np.random.default_rng(seed)).random(size)
    z = space.lower + unit * (space.upper - space.lower)
    integral = space.integrality
    z[:, integral] = np.round(z[:, integral])
    return z


def _run_differential_evolution(problem: _Problem) -> str:
    # Here, not at import: scipy.optimize is a tenth of a second every other run need not pay.
    from scipy.optimize import NonlinearConstraint, differential_evolution

    spec, space = problem.spec, problem.space

    def objective(z: np.ndarray) -> np.ndarray:  # z: variables × designs
        f, _ = problem.minimization(problem.evaluate(z.T))
        return f[:, 0]

    def violation(z: np.ndarray) -> np.ndarray:
        _, g = problem.minimization(problem.evaluate(z.T))
        return g.T

    n_constraints = len(spec.constraints) + 1  # + "the objective has a value"
    constraint = NonlinearConstraint(violation, -np.inf, np.zeros(n_constraints))
    result = differential_evolution(
        objective, list(zip(space.lower, space.upper)), strategy="best1bin",
        maxiter=spec.algorithm.generations, init=_initial_population(space, spec.algorithm.population,
                                                                      spec.seed),
        tol=0.0, atol=0.0, polish=False, rng=np.random.default_rng(spec.seed),
        integrality=space.integrality, vectorized=True, updating="deferred",
        constraints=constraint)
    return str(result.message)


def _run_nsga2(problem: _Problem) -> str:
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.problem import Problem
    from pymoo.optimize import minimize

    spec, space = problem.spec, problem.space
    integral = space.integrality
    lower = np.where(integral, space.lower - 0.5 + 1e-9, space.lower)
    upper = np.where(integral, space.upper + 0.5 - 1e-9, space.upper)
    n_constraints = len(spec.constraints) + 1

    class _Design(Problem):
        def __init__(self):
            super().__init__(n_var=len(space.names), n_obj=len(spec.objectives),
                             n_ieq_constr=n_constraints, xl=lower, xu=upper)

        def _evaluate(self, x, out, *args, **kwargs):
            f, g = problem.minimization(problem.evaluate(x))
            out["F"] = f
            out["G"] = g

    initial = _initial_population(space, spec.algorithm.population, spec.seed)
    result = minimize(_Design(), NSGA2(pop_size=spec.algorithm.population, sampling=initial,
                                       eliminate_duplicates=True),
                      ("n_gen", spec.algorithm.generations + 1), seed=spec.seed, verbose=False)
    return f"NSGA-II: {result.algorithm.n_gen - 1 if result.algorithm.n_gen else 0} generations"


def _verify(problem: _Problem, chosen: list[Evaluation], verifier: PointEvaluator) -> list[dict]:
    """Re-run the chosen designs (their cases simulated again, ``limit`` quantities searched
    again) and judge them again."""
    again = _Problem(problem.config, verifier, problem.space)  # its own limit searches
    results = verifier.evaluate([e.point for e in chosen])
    out = []
    for evaluation, result in zip(chosen, results):
        objectives, violations = again.judge(result)
        same = [abs(a - b) if math.isfinite(a) and math.isfinite(b) else
                (0.0 if (math.isnan(a) and math.isnan(b)) else math.inf)
                for a, b in zip(objectives, evaluation.objectives)]
        out.append({"index": evaluation.index, "point": dict(evaluation.point),
                    "objectives": objectives, "violations": violations,
                    "constraints_satisfied": (all(v == 0 for v in violations) and not result.error
                                              and all(math.isfinite(f) for f in objectives)),
                    "objective_difference": max(same) if same else 0.0})
    return out


def run_optimize(config: StudyConfig, evaluator: PointEvaluator, verifier: PointEvaluator,
                 progress=None) -> dict:
    """The ``optimize.json`` document of the study's ``optimize`` section.

    Parameters
    ----------
    evaluator : PointEvaluator
        Evaluates the designs the optimizer asks for (with a folder: resumable).
    verifier : PointEvaluator
        An evaluator without stored rows, for the verification re-run.
    progress : callable, optional
        Called with the number of new designs of each batch.
    """
    spec = config.optimize
    problem = _Problem(config, evaluator, DesignSpace.of(spec), progress)
    kind = spec.algorithm_kind
    message = (_run_differential_evolution(problem) if kind == "differential_evolution"
               else _run_nsga2(problem))
    evaluations = problem.evaluations
    feasible = [e for e in evaluations if e.feasible]
    document = {
        "algorithm": kind, "seed": spec.seed, "population": spec.algorithm.population,
        "generations": spec.algorithm.generations, "message": message,
        "variables": list(problem.space.names),
        "objectives": [{"label": q.label, "sense": q.sense} for q in spec.objectives],
        "constraints": [c.label for c in spec.constraints],
        "evaluations": [e.record() for e in evaluations],
        "feasible_evaluations": len(feasible),
    }
    if not feasible:
        f, g = problem.minimization(evaluations) if evaluations else (None, None)
        least = int(np.argmin(g.sum(axis=1))) if evaluations else None
        document.update(status="infeasible", best=None, pareto=[], chosen=None,
                        least_violation=None if least is None else evaluations[least].record(),
                        verification=[])
        return document
    f, _ = problem.minimization(feasible)
    if len(spec.objectives) == 1:
        order = int(np.argmin(f[:, 0]))  # the first of equal values: the earliest evaluation
        members = [feasible[order]]
        chosen = feasible[order]
    else:
        mask = pareto_mask(f)
        members = [e for e, keep in zip(feasible, mask) if keep]
        members.sort(key=lambda e: tuple(e.objectives))
        chosen = members[compromise(problem.minimization(members)[0])]
    verify = [chosen] + [m for m in members if m is not chosen][:_VERIFY_MAX - 1]
    document.update(
        status="found", best=chosen.record() if len(spec.objectives) == 1 else None,
        pareto=[m.record() for m in members] if len(spec.objectives) > 1 else [],
        chosen=chosen.record(), verification=_verify(problem, verify, verifier))
    return document
