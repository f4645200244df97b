"""`prfit.Problem` and the optimizer adapters on the `null:<d>` model, whose records are known
exactly (`test_client.expected_records`); `run_tests.sh` installs every optimizer, pinned. The
examples on a real structure are in `test_optimizers.py`."""

from __future__ import annotations

import copy
import pickle
import sys

import numpy as np
import prfit
import pytest
from prfit import adapters
from test_client import expected_records, params

# Record columns of null:<d>: fval 0, objectives 4:6 (sum_sq, sum_abs), constraint 8 (max_minus_one).
F_ALL, G_ALL = slice(4, 6), slice(8, 9)


@pytest.fixture(scope="module")
def null4(client):
    return client.load_model("null:4")


class DelegatingEvaluator:
    """An evaluator that is not a `prfit.Client`: only `load_model` and `evaluate`, passed on."""

    def __init__(self, client):
        self._client = client
        self.calls = 0

    def load_model(self, structure, task="hrc"):
        return self._client.load_model(structure, task)

    def evaluate(self, model, X):
        self.calls += 1
        return self._client.evaluate(model, X)


def batches(client, run):
    """``(result of run(), batches, particles)`` the server counted during ``run()``."""
    before = client.stats()
    out = run()
    after = client.stats()
    return out, after["batches"] - before["batches"], after["particles"] - before["particles"]


# -- Problem ----------------------------------------------------------------------------------


def test_problem_layout_and_selection(client, null4):
    p = prfit.Problem(client, null4)
    assert (p.dim, p.names, p.n_obj, p.objective_names) == (4, ("x0", "x1", "x2", "x3"), 1, ("fval",))
    np.testing.assert_array_equal(p.lower, -np.ones(4))
    np.testing.assert_array_equal(p.upper, np.ones(4))
    assert (p.n_constr, p.constraint_names) == (1, ("max_minus_one",))
    names = null4.objective_names
    assert prfit.Problem(client, null4, objective="objectives").objective_names == names
    assert prfit.Problem(client, null4, objective=[names[1]]).objective_names == (names[1],)
    assert prfit.Problem(client, null4, constraints="none").n_constr == 0
    assert prfit.Problem(client, null4, constraints="hard").n_constr == 0
    assert prfit.Problem(client, null4, constraints=["max_minus_one"]).n_constr == 1
    assert adapters.constraint_indices(null4, "all").tolist() == [0]
    with pytest.raises(ValueError, match="unknown constraints"):
        prfit.Problem(client, null4, constraints=["nope"])
    with pytest.raises(ValueError, match="objective must be"):
        prfit.Problem(client, null4, objective=["nope"])
    with pytest.raises(ValueError, match="objective must be"):
        prfit.Problem(client, null4, objective=[])


def test_problem_evaluates_exactly_and_counts(client, null4):
    p = prfit.Problem(client, null4, objective="objectives")
    X1, X2 = params(10, 4, 40), params(7, 4, 41)
    e1, e2 = expected_records(X1), expected_records(X2)
    (f, g, r), n_batches, n_particles = batches(client, lambda: p.evaluate(X1))
    assert (n_batches, n_particles) == (1, 10)
    np.testing.assert_array_equal(f, e1[:, F_ALL])
    np.testing.assert_array_equal(g, e1[:, G_ALL])
    np.testing.assert_array_equal(r.fval, e1[:, 0])
    np.testing.assert_array_equal(p.evaluate(X2).F, e2[:, F_ALL])
    assert (p.n_evaluations, p.n_batches) == (17, 2)
    assert p.batch_best_fval == [float(e1[:, 0].min()), float(e2[:, 0].min())]
    all_fval = np.concatenate([e1[:, 0], e2[:, 0]])
    assert p.best_fval == all_fval.min()
    np.testing.assert_array_equal(p.best_x, np.vstack([X1, X2])[int(np.argmin(all_fval))])
    # An empty batch is no batch.
    p.evaluate(np.empty((0, 4)))
    assert (p.n_evaluations, p.n_batches) == (17, 2)
    # fval as the single value; loss needs a single value.
    scalar = prfit.Problem(client, null4)
    np.testing.assert_array_equal(scalar.loss(X1), e1[:, 0])
    with pytest.raises(ValueError, match="one objective"):
        p.loss(X1)


def test_problem_keeps_the_first_of_equal_best(client, null4):
    p = prfit.Problem(client, null4)
    X = np.array([[0.5, 0, 0, 0], [0, 0.5, 0, 0], [0.9, 0, 0, 0]])
    p.evaluate(X)
    p.evaluate(X[::-1].copy())
    np.testing.assert_array_equal(p.best_x, X[0])
    assert p.best_fval == 0.25


def test_problem_unreached_constraints_are_violated(client):
    # A non-finite particle reaches no check: its constraint is NaN on the wire.
    m = client.load_model("null:3")
    X = np.array([[0.0, np.nan, 0.0]])
    raw = client.evaluate(m, X).constraints
    assert np.isnan(raw).all()
    assert prfit.Problem(client, m).evaluate(X).G.tolist() == [[1e6]]
    assert prfit.Problem(client, m, unreached=7.0).evaluate(X).G.tolist() == [[7.0]]


def test_problem_takes_any_evaluator_and_survives_copies(client, null4):
    ev = DelegatingEvaluator(client)
    p = prfit.Problem(ev, "null:4", objective="objectives")
    assert p.model.model_id == null4.model_id
    X = params(5, 4, 42)
    np.testing.assert_array_equal(p.evaluate(X).F, expected_records(X)[:, F_ALL])
    assert ev.calls == 1 and p.n_evaluations == 5
    # Optimizers that deep-copy their problem keep counting on the same object.
    assert copy.deepcopy(p) is p
    # A pickled problem (with a picklable evaluator) evaluates and counts on in its copy.
    q = pickle.loads(pickle.dumps(prfit.Problem(client, null4)))
    np.testing.assert_array_equal(q.loss(X), expected_records(X)[:, 0])
    assert (q.n_evaluations, q.n_batches) == (5, 1)
    assert "null:4" in repr(q)


def test_as_problem_checks_its_arguments(client, null4):
    p = prfit.Problem(client, null4)
    assert adapters.as_problem(p) is p
    with pytest.raises(TypeError, match="either a prfit.Problem"):
        adapters.as_problem(p, null4)
    with pytest.raises(TypeError, match="needs a model"):
        adapters.as_problem(client)
    with pytest.raises(TypeError, match="unknown problem options"):
        adapters.as_problem(client, null4, objectives="fval")


def test_missing_libraries_raise_a_clear_import_error(client, null4, monkeypatch):
    p = prfit.Problem(client, null4, constraints="none")
    monkeypatch.setattr(adapters, "_PYMOO_CLASS", None)
    monkeypatch.setitem(sys.modules, "pymoo.core.problem", None)
    with pytest.raises(ImportError, match="pip install pymoo"):
        adapters.pymoo_problem(client, null4)
    with pytest.raises(ImportError, match="pip install pymoo"):
        adapters.PymooProblem  # noqa: B018 - attribute access builds the class
    calls = [
        ("pygmo", lambda: adapters.pygmo_problem(p)),
        ("pygmo", adapters.pygmo_bfe),
        ("optuna", lambda: adapters.create_optuna_study(p)),
        ("nevergrad", lambda: adapters.nevergrad_optimizer(p, 10, 2)),
        ("scipy", lambda: adapters.scipy_bounds(p)),
        ("cma", lambda: adapters.cma_strategy(p)),
        ("pyswarms", lambda: adapters.pyswarms_global_best(p, 4)),
    ]
    for module, call in calls:
        monkeypatch.setitem(sys.modules, module, None)
        if module == "scipy":
            monkeypatch.setitem(sys.modules, "scipy.optimize", None)
        with pytest.raises(ImportError, match=f"pip install {module}"):
            call()


def test_single_value_adapters_refuse_what_they_cannot_optimize(client, null4):
    multi = prfit.Problem(client, null4, objective="objectives", constraints="none")
    constrained = prfit.Problem(client, null4)
    for make in (adapters.scipy_objective, adapters.cma_strategy, lambda p: adapters.pyswarms_global_best(p, 4)):
        with pytest.raises(ValueError, match="minimizes one value"):
            make(multi)
        with pytest.raises(ValueError, match="constraints='none'"):
            make(constrained)
    with pytest.raises(ValueError, match="minimizes one value"):
        adapters.nevergrad_optimizer(multi, 10, 2)


# -- pymoo ------------------------------------------------------------------------------------


def test_pymoo_problem_is_vectorized_and_exact(client, null4):
    problem = adapters.PymooProblem(client, null4)
    assert (problem.n_var, problem.n_obj, problem.n_ieq_constr) == (4, 2, 1)
    np.testing.assert_array_equal(problem.xl, -np.ones(4))
    X = params(10, 4, 30)
    out = problem.evaluate(X, return_as_dictionary=True)
    e = expected_records(X)
    np.testing.assert_array_equal(out["F"], e[:, F_ALL])
    np.testing.assert_array_equal(out["G"], e[:, G_ALL])
    np.testing.assert_array_equal(out["fval"], e[:, 0])
    assert problem.last_result is not None and len(problem.last_result) == 10
    assert problem.prfit_problem.n_evaluations == 10
    scalar = adapters.pymoo_problem(client, null4, objective="fval", constraints="none")
    assert (scalar.n_obj, scalar.n_ieq_constr) == (1, 0)
    np.testing.assert_array_equal(scalar.evaluate(X), e[:, :1])
    shared = prfit.Problem(client, null4)
    assert adapters.PymooProblem(shared).prfit_problem is shared


def test_pymoo_nsga2_runs_one_batch_per_generation(client, null4):
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.optimize import minimize

    problem = adapters.PymooProblem(client, null4)
    res, n_batches, n_particles = batches(
        client, lambda: minimize(problem, NSGA2(pop_size=12), ("n_gen", 4), seed=1, verbose=False)
    )
    p = problem.prfit_problem
    assert (p.n_batches, p.n_evaluations) == (n_batches, n_particles)
    assert n_batches == 4 and n_particles == 48, "populations must be evaluated as whole batches"
    assert res.F.shape[1] == 2 and np.isfinite(res.F).all()
    assert res.pop.get("stage").tolist() == [0.0] * len(res.pop)


# -- pygmo ------------------------------------------------------------------------------------


def test_pygmo_udp_without_pygmo(client, null4):
    udp = adapters.PygmoUDP(client, null4)
    lo, hi = udp.get_bounds()
    np.testing.assert_array_equal(lo, -np.ones(4))
    np.testing.assert_array_equal(hi, np.ones(4))
    assert (udp.get_nobj(), udp.get_nic(), udp.get_nec()) == (2, 1, 0)
    assert udp.has_batch_fitness() and "null:4" in udp.get_name()
    X = params(6, 4, 31)
    e = expected_records(X)
    want = np.hstack([e[:, F_ALL], e[:, G_ALL]])
    np.testing.assert_array_equal(udp.fitness(X[0]), want[0])
    np.testing.assert_array_equal(udp.batch_fitness(X.reshape(-1)), want.reshape(-1))
    # Picklable for multiprocessing islands: the client reconnects by service name.
    udp2 = pickle.loads(pickle.dumps(udp))
    np.testing.assert_array_equal(udp2.batch_fitness(X.reshape(-1)), want.reshape(-1))


def test_pygmo_bfe_evaluates_each_generation_as_one_batch(client, null4):
    import pygmo as pg

    p = prfit.Problem(client, null4, constraints="none")
    prob = adapters.pygmo_problem(p)
    bfe = adapters.pygmo_bfe()

    def evolve():
        pop = pg.population(prob, size=16, b=bfe, seed=3)
        algo = pg.pso_gen(gen=5, seed=3)
        algo.set_bfe(bfe)
        return pg.algorithm(algo).evolve(pop)

    pop, n_batches, n_particles = batches(client, evolve)
    # pygmo copies the problem; the copies count on the same prfit.Problem.
    assert (p.n_batches, p.n_evaluations) == (n_batches, n_particles) == (6, 96)
    assert pop.champion_f[0] == p.best_fval <= p.batch_best_fval[0]


def test_pygmo_problem_evolves_without_bfe(client, null4):
    import pygmo as pg

    prob = adapters.pygmo_problem(client, null4, objective="fval", constraints="none")
    pop = pg.population(prob, size=16, seed=3)
    pop = pg.algorithm(pg.sade(gen=5)).evolve(pop)
    assert pop.champion_f[0] <= 4.0


# -- Optuna -----------------------------------------------------------------------------------


class FakeTrial:
    """Minimal stand-in for optuna.Trial (suggest_float, user attributes)."""

    def __init__(self, values):
        self.values = list(values)
        self.user_attrs = {}
        self.suggested = []

    def suggest_float(self, name, low, high):
        self.suggested.append((name, low, high))
        return self.values[len(self.suggested) - 1]

    def set_user_attr(self, key, value):
        self.user_attrs[key] = value


def test_optuna_objective_with_a_duck_typed_trial(client, null4):
    x = [0.5, -0.25, 1.0, 0.0]
    e = expected_records([x])[0]
    trial = FakeTrial(x)
    assert adapters.optuna_objective(client, null4)(trial) == e[0]
    assert trial.suggested == [(f"x{i}", -1.0, 1.0) for i in range(4)]
    assert trial.user_attrs["stage"] == "valid" and trial.user_attrs["fval"] == e[0]
    assert adapters.optuna_constraints(trial) == [e[8]]
    multi = prfit.Problem(client, null4, objective="objectives")
    assert adapters.optuna_objective(multi)(FakeTrial(x)) == (e[4], e[5])
    assert adapters.optuna_directions(multi) == ["minimize", "minimize"]


def test_optuna_study_optimizes_one_trial_at_a_time(client, null4):
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = adapters.create_optuna_study(client, null4, sampler=optuna.samplers.TPESampler(seed=2))
    study.optimize(adapters.optuna_objective(client, null4), n_trials=10)
    assert len(study.trials) == 10 and study.best_value <= 4.0
    t = study.trials[0]
    g = t.user_attrs["constraints"]
    assert g == [expected_records([list(t.params.values())])[0][8]]
    assert dict(t.constraints) == {"max_minus_one": g[0]}


def test_optuna_batch_asks_and_tells_one_batch(client, null4):
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    p = prfit.Problem(client, null4, objective="objectives")
    study = adapters.create_optuna_study(p, sampler=optuna.samplers.NSGAIISampler(population_size=8, seed=4))
    assert [d.name for d in study.directions] == ["MINIMIZE", "MINIMIZE"]
    trials, n_batches, n_particles = batches(
        client, lambda: [t for _ in range(3) for t in adapters.optuna_batch(study, p, 8)]
    )
    assert (n_batches, n_particles) == (p.n_batches, p.n_evaluations) == (3, 24)
    assert len(study.trials) == 24 and all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)
    X = np.array([[t.params[f"x{i}"] for i in range(4)] for t in trials])
    e = expected_records(X)
    np.testing.assert_array_equal(np.array([t.values for t in trials]), e[:, F_ALL])
    assert [t.constraints["max_minus_one"] for t in trials] == e[:, 8].tolist()
    assert [t.user_attrs["fval"] for t in trials] == e[:, 0].tolist()


# -- nevergrad, SciPy, cma, pyswarms ---------------------------------------------------------


def test_nevergrad_steps_are_batches(client, null4):
    p = prfit.Problem(client, null4, constraints="none")
    opt = adapters.nevergrad_optimizer(p, budget=40, num_workers=8, optimizer="TwoPointsDE", seed=5)
    _, n_batches, n_particles = batches(client, lambda: [adapters.nevergrad_step(opt, p) for _ in range(5)])
    assert (n_batches, n_particles) == (p.n_batches, p.n_evaluations) == (5, 40)
    assert opt.num_tell == 40 and len(p.batch_best_fval) == 5
    assert p.best_fval == min(p.batch_best_fval)
    # With constraints, nevergrad gets them as the violation; the losses stay the problem's.
    constrained = prfit.Problem(client, null4)
    opt2 = adapters.nevergrad_optimizer(constrained, budget=8, num_workers=4, seed=5)
    assert adapters.nevergrad_step(opt2, constrained, 3) == 3 and opt2.num_tell == 3


def test_scipy_vectorized_objective_takes_columns(client, null4):
    from scipy.optimize import differential_evolution

    p = prfit.Problem(client, null4, constraints="none")
    X = params(6, 4, 43)
    np.testing.assert_array_equal(adapters.scipy_objective(p)(X.T), expected_records(X)[:, 0])
    res, n_batches, n_particles = batches(
        client,
        lambda: differential_evolution(
            adapters.scipy_objective(p),
            adapters.scipy_bounds(p),
            popsize=3,
            maxiter=4,
            tol=0.0,
            polish=False,
            vectorized=True,
            updating="deferred",
            rng=6,
        ),
    )
    assert (n_batches, n_particles) == (p.n_batches - 1, p.n_evaluations - 6) == (5, 60)
    assert res.fun == p.best_fval


def test_cma_steps_are_batches(client, null4):
    p = prfit.Problem(client, null4, constraints="none")
    es = adapters.cma_strategy(p, popsize=10, seed=7)
    sizes, n_batches, n_particles = batches(client, lambda: [adapters.cma_step(es, p) for _ in range(4)])
    assert sizes == [10] * 4 and (n_batches, n_particles) == (p.n_batches, p.n_evaluations) == (4, 40)
    assert es.result.fbest == p.best_fval


def test_pyswarms_iterations_are_batches(client, null4, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # importing pyswarms creates ./report.log
    p = prfit.Problem(client, null4, constraints="none")
    np.random.seed(8)
    pso = adapters.pyswarms_global_best(p, 10)
    (cost, pos), n_batches, n_particles = batches(client, lambda: pso.optimize(p.loss, iters=5, verbose=False))
    assert (n_batches, n_particles) == (p.n_batches, p.n_evaluations) == (5, 50)
    assert cost == p.best_fval
    np.testing.assert_array_equal(pos, p.best_x)


def test_adapters_accept_structure_names(client):
    udp = adapters.PygmoUDP(client, "null:3", constraints="none")
    assert udp.get_nic() == 0 and udp.prfit_model.dim == 3
    assert isinstance(udp.prfit_model, prfit.Model)
