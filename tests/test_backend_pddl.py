"""PDDL from the knowledge base: it parses with our grammar and Fast Downward solves it."""

from __future__ import annotations

import pytest

from demo2prog import grammars


@pytest.fixture(scope="module")
def pddl(compiled):
    return compiled.artifacts["pddl/domain.pddl"], compiled.artifacts["pddl/problem.pddl"]


def test_grammar_reads_back_the_model(pddl, compiled):
    grammar = grammars.load("pddl")
    domain, problem = grammar.parse_domain(pddl[0]), grammar.parse_problem(pddl[1])
    model = compiled.tasks.planning
    assert problem["domain"] == domain["name"] == model.domain
    assert {a["name"] for a in domain["actions"]} == {"insert-terminal-block", "pick-and-place", "screw-tighten"}
    insert = next(a for a in domain["actions"] if a["name"] == "insert-terminal-block")
    parameters = dict(insert["parameters"])
    assert parameters["?part"] == "terminalblock" and parameters["?to"] == "dinrail"
    assert {"negated": True, "predicate": "ison", "args": ["?part", "?from"]} in insert["effect"]
    goal = {(g["predicate"], *g["args"]) for g in problem["goal"]}
    assert ("ison", "tb1", "rail1") in goal and ("hasskillapplied", "s3", "screwtightenskill") in goal
    assert len(goal) == len(compiled.tasks.final_state)
    init = {(p, *args) for p, args in problem["init"]}
    assert ("ison", "tb1", "tray_blocks") in init and ("issubdeviceof", "spindle", "irb120") in init


def test_names_map_back_to_the_knowledge_base(compiled):
    names = compiled.tasks.planning.names
    assert names["isOn"] == "http://demo2prog.org/ontology/workcell#isOn"
    assert names["TerminalBlock"] == "http://demo2prog.org/ontology/control_cabinet#TerminalBlock"
    assert names["tb1"].endswith("#obj_tb1")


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
    assert robots == {"irb120"}  # only its spindle offers the skill
