"""PDDL: the files parse with our grammar and are solved by Fast Downward (unified-planning)."""

from __future__ import annotations

import pytest

from demo2prog import grammars


@pytest.fixture(scope="module")
def pddl(compiled):
    return compiled.artifacts["pddl/domain.pddl"], compiled.artifacts["pddl/problem.pddl"]


def test_grammar_reads_back_the_ir(pddl, compiled):
    grammar = grammars.load("pddl")
    domain, problem = grammar.parse_domain(pddl[0]), grammar.parse_problem(pddl[1])
    assert problem["domain"] == domain["name"]
    assert {a["name"] for a in domain["actions"]} == {"insert-terminal-block", "pick-and-place", "screw-tighten"}
    insert = next(a for a in domain["actions"] if a["name"] == "insert-terminal-block")
    assert dict(insert["parameters"])["?p"] == "terminalblock" and dict(insert["parameters"])["?to"] == "dinrail"
    goal = {(g["predicate"], *g["args"]) for g in problem["goal"]}
    expected = {(f.predicate.lower(), *(a.lower() for a in f.arguments)) for f in compiled.tasks.final_state}
    assert goal == expected
    init = {(p, *args) for p, args in problem["init"]}
    assert {(f.predicate, *f.arguments) for f in compiled.tasks.initial_state} <= init
    types = dict(problem["objects"])
    assert types["tb6"] == "groundterminalblock" and types["ur5e"] == "robot"


def test_fast_downward_solves_it_with_one_step_per_task(pddl, compiled, tmp_path):
    from unified_planning.io import PDDLReader
    from unified_planning.shortcuts import OneshotPlanner, get_environment

    get_environment().credits_stream = None
    (tmp_path / "domain.pddl").write_text(pddl[0])
    (tmp_path / "problem.pddl").write_text(pddl[1])
    problem = PDDLReader().parse_problem(str(tmp_path / "domain.pddl"), str(tmp_path / "problem.pddl"))
    with OneshotPlanner(name="fast-downward") as planner:
        result = planner.solve(problem)
    assert result.plan is not None, result.status
    steps = [a.action.name for a in result.plan.actions]
    assert len(steps) == len(compiled.tasks.tasks)
    assert steps.count("screw-tighten") == 4 and steps.count("insert-terminal-block") == 8
    robots = {str(a.actual_parameters[0]) for a in result.plan.actions if a.action.name == "screw-tighten"}
    assert robots == {"irb120"}
