"""Optimizer adapters (pymoo, pygmo, Optuna); `run_tests.sh` installs all three, pinned."""

from __future__ import annotations

import pickle
import sys

import numpy as np
import prfit
import pytest
from prfit import adapters
from test_client import expected_records, params


@pytest.fixture(scope="module")
def null4(client):
    return client.load_model("null:4")


def test_constraint_selection(null4):
    assert adapters.constraint_indices(null4, "all").tolist() == [0]
    assert adapters.constraint_indices(null4, "none").tolist() == []
    assert adapters.constraint_indices(null4, "hard").tolist() == []
    assert adapters.constraint_indices(null4, ["max_minus_one"]).tolist() == [0]
    with pytest.raises(ValueError):
        adapters.constraint_indices(null4, ["nope"])


def test_missing_libraries_raise_a_clear_import_error(client, null4, monkeypatch):
    monkeypatch.setattr(adapters, "_PYMOO_CLASS", None)
    monkeypatch.setitem(sys.modules, "pymoo.core.problem", None)
    with pytest.raises(ImportError, match="pip install pymoo"):
        adapters.pymoo_problem(client, null4)
    with pytest.raises(ImportError, match="pip install pymoo"):
        adapters.PymooProblem  # noqa: B018 - attribute access builds the class
    monkeypatch.setitem(sys.modules, "pygmo", None)
    with pytest.raises(ImportError, match="pip install pygmo"):
        adapters.pygmo_problem(client, null4)
    monkeypatch.setitem(sys.modules, "optuna", None)
    with pytest.raises(ImportError, match="pip install optuna"):
        adapters.create_optuna_study(client, null4)


# -- pymoo ------------------------------------------------------------------------------------


def test_pymoo_problem_is_vectorized_and_exact(client, null4):
    problem = adapters.PymooProblem(client, null4)
    assert (problem.n_var, problem.n_obj, problem.n_ieq_constr) == (4, 2, 1)
    np.testing.assert_array_equal(problem.xl, -np.ones(4))
    X = params(10, 4, 30)
    out = problem.evaluate(X, return_as_dictionary=True)
    e = expected_records(X)
    np.testing.assert_array_equal(out["F"], e[:, 4:6])
    np.testing.assert_array_equal(out["G"], e[:, 8:9])
    np.testing.assert_array_equal(out["fval"], e[:, 0])
    assert problem.last_result is not None and len(problem.last_result) == 10
    scalar = adapters.pymoo_problem(client, null4, objectives="fval", constraints="none")
    assert (scalar.n_obj, scalar.n_ieq_constr) == (1, 0)
    np.testing.assert_array_equal(scalar.evaluate(X), e[:, :1])


def test_pymoo_nsga2_runs_one_batch_per_generation(client, null4):
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.optimize import minimize

    problem = adapters.PymooProblem(client, null4)
    before = client.stats()
    res = minimize(problem, NSGA2(pop_size=12), ("n_gen", 4), seed=1, verbose=False)
    after = client.stats()
    batches = after["batches"] - before["batches"]
    particles = after["particles"] - before["particles"]
    assert 1 <= batches <= 4, f"{batches} batches for 4 generations"
    assert particles >= 12 * batches - 12, "populations must be evaluated as whole batches"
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
    want = np.hstack([e[:, 4:6], e[:, 8:9]])
    np.testing.assert_array_equal(udp.fitness(X[0]), want[0])
    np.testing.assert_array_equal(udp.batch_fitness(X.reshape(-1)), want.reshape(-1))
    # Picklable for multiprocessing islands: the client reconnects by service name.
    udp2 = pickle.loads(pickle.dumps(udp))
    np.testing.assert_array_equal(udp2.batch_fitness(X.reshape(-1)), want.reshape(-1))


def test_pygmo_problem_evolves(client, null4):
    import pygmo as pg

    prob = adapters.pygmo_problem(client, null4, objectives="fval", constraints="none")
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
    multi = adapters.optuna_objective(client, null4, objectives="objectives")
    assert multi(FakeTrial(x)) == (e[4], e[5])
    assert adapters.optuna_directions(null4, "objectives") == ["minimize", "minimize"]


def test_optuna_study_optimizes(client, null4):
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = adapters.create_optuna_study(client, null4)
    study.optimize(adapters.optuna_objective(client, null4), n_trials=10)
    assert len(study.trials) == 10 and study.best_value <= 4.0
    t = study.trials[0]
    g = t.user_attrs["constraints"]
    assert g == [expected_records([list(t.params.values())])[0][8]]
    if hasattr(t, "constraints"):  # Optuna >= 5
        assert dict(t.constraints) == {"max_minus_one": g[0]}


def test_adapters_accept_structure_names(client):
    udp = adapters.PygmoUDP(client, "null:3", constraints="none")
    assert udp.get_nic() == 0 and udp.prfit_model.dim == 3
    assert isinstance(udp.prfit_model, prfit.Model)
