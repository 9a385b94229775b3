"""The facet search's branch and bound: the same order as the bounds of all assignments."""

import copy
import dataclasses
import itertools
from pathlib import Path

import numpy as np
import pytest

from grasp_bmi_ros.planner import load_problem, plan
from grasp_bmi_ros.planner.facet_search import FacetSearch
from grasp_bmi_ros.planner.optimization import Search, optimize

CONFIG = Path(__file__).resolve().parents[1] / "config"


def facet_search(name):
    problem = load_problem(CONFIG / name)
    search = Search(problem, plan(problem), None, None, 0.0)
    return FacetSearch(search.shape, problem.contacts, search.base, search.weight,
                       problem.friction_coefficient)


def test_the_branch_and_bound_yields_every_assignment_in_order_of_its_bound():
    finder = facet_search("pebble.yaml")
    rows = np.array(list(itertools.combinations_with_replacement(
        range(len(finder.shape.facets)), finder.contacts)))
    bounds = finder.upper_bounds(rows)
    order = np.argsort(-bounds, kind="stable")
    counts = {}
    ranked = [(a.facets, a.bound) for a in finder.ranked(counts)]
    assert ranked == [(tuple(int(k) for k in rows[i]), bounds[i]) for i in order
                      if bounds[i] > 0]
    assert counts["highest bound left"] == 0.0


def test_on_the_torus_no_assignment_left_behind_has_a_higher_bound():
    # 766480 assignments: the first 200 of ``ranked`` against a random sample of all.
    finder = facet_search("torus.yaml")
    counts = {}
    ranked = finder.ranked(counts)
    first = [next(ranked) for _ in range(200)]
    ranked.close()
    assert counts["bounds computed"] < 20000
    bounds = [a.bound for a in first]
    assert bounds == sorted(bounds, reverse=True)
    assert counts["highest bound left"] <= bounds[-1]
    facets = [a.facets for a in first]
    assert len(set(facets)) == 200 and all(list(f) == sorted(f) for f in facets)
    assert finder.upper_bounds(np.array(facets)) == pytest.approx(bounds, abs=0)
    rng = np.random.default_rng(0)
    sample = np.sort(rng.integers(0, len(finder.shape.facets), size=(50000, 4)), axis=1)
    sample_bounds = finder.upper_bounds(sample)
    above = {tuple(int(k) for k in row) for row, b in zip(sample, sample_bounds)
             if b > bounds[-1]}
    assert above and above <= set(facets)


def test_a_mesh_ends_at_the_same_q1_from_three_starts(monkeypatch, short_facet_search):
    # The facet search never sees the start: it runs once here and is reused for the
    # other starts; with short_facet_search this test takes seconds.
    best, found = FacetSearch.best, []

    def once(self, should_stop):
        found[:] = found or [best(self, should_stop)]
        return copy.deepcopy(found[0])  # best_on_facets polishes the kept assignments

    monkeypatch.setattr(FacetSearch, "best", once)
    # A wedge (8 facets, 4 contacts) on 4-edge pyramids, as the facet search scores them.
    problem = dataclasses.replace(load_problem(CONFIG / "mesh.yaml"), cone="linearized")
    starts, ends = [], []
    for seed in (0, 1, 2):
        start = plan(dataclasses.replace(problem, seed=seed))
        result = optimize(problem, "alternation", iterations=3, start=start)
        assert result.status == "converged" and not result.verification["reasons"]
        assert 0 < result.q1_lower_bound <= result.q1
        starts.append(start.q1)
        ends.append(result.q1)
    assert len(set(starts)) == 3
    assert min(ends) > 1.5 * max(starts)
    assert max(ends) <= 1.02 * min(ends), ends
