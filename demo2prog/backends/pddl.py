"""PDDL backend: a STRIPS domain with typing and a problem whose goal is the final world
state of the demonstration (templates/pddl/).

- types: the OWL classes of the objects involved (and of the task parameters), under
  `physicalobject`, plus `robot` and `skill`;
- predicates: (on ?o ?s) what stands on what, (applied ?k ?o) a tool skill was applied to
  an object, (offers ?r ?k) a robot (through one of its end effectors) offers a skill;
- one action per task template used, its parameter types from the template's
  parameterType in the ontology, its effect from the template's motion pattern;
- problem: objects with their most specific class, the initial state before the first
  action, the goal = the state after the last one.

Names are mangled to PDDL's rules (a letter, then letters, digits, '-' and '_'; PDDL is
case-insensitive, so everything is lower case).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from demo2prog.backends.base import EmitContext, render
from demo2prog.backends.mangle import Mangler, quote_comment
from demo2prog.ir.tasks import Task

RESERVED = frozenset(
    """define domain problem requirements types constants predicates action parameters
    precondition effect and or not imply exists forall when either object objects init goal
    strips typing""".split()
)
MAX_NAME = 64
ROOT_TYPE = "PhysicalObject"


@dataclass(frozen=True)
class _Schema:
    name: str
    pattern: str
    skill: str
    parameter_types: tuple[tuple[str, str], ...]  # (template parameter, OWL class)


def _kebab(name: str) -> str:
    """CamelCase -> camel-case, the usual PDDL spelling."""
    return re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "-", name).lower()


class PddlBackend:
    name = "pddl"
    controllers = ()

    def emit(self, context: EmitContext) -> dict[str, str]:
        names = Mangler(MAX_NAME, RESERVED, case_sensitive=False)

        def n(value: str) -> str:
            return names(value.lower())

        tasks = context.tasks
        schemas = _schemas(tasks.tasks, context)
        classes = _object_classes(context)
        hierarchy = _type_hierarchy(context, set(classes.values()) | {t for s in schemas for _, t in s.parameter_types})
        skills = sorted({s.skill for s in schemas})
        offers = sorted(
            {(robot.id, skill) for robot in context.cell.robots for skill in skills if _robot_offers(context, robot.id, skill)}
        )
        facts_init = [(f.predicate, [n(a) for a in f.arguments]) for f in tasks.initial_state]
        facts_goal = [(f.predicate, [n(a) for a in f.arguments]) for f in tasks.final_state]
        used = {a for _, args in facts_init + facts_goal for a in args}
        objects = sorted((n(o), n(c)) for o, c in classes.items() if n(o) in used)
        domain_name = n(context.cell.name)
        values = dict(
            header=quote_comment(context.header),
            domain=domain_name,
            problem=n(f"{context.cell.name}-{_stem(context.demo)}"),
            types=[(n(child), n(parent)) for child, parent in hierarchy],
            actions=[_action(s, n) for s in schemas],
            objects=objects,
            robots=sorted(n(r.id) for r in context.cell.robots),
            skills=[n(s) for s in skills],
            init=sorted(facts_init + [("offers", [n(r), n(k)]) for r, k in offers]),
            goal=sorted(facts_goal),
        )
        return {
            "pddl/domain.pddl": render("pddl/domain.pddl.j2", **values),
            "pddl/problem.pddl": render("pddl/problem.pddl.j2", **values),
        }


def _stem(path: str) -> str:
    name = path.replace("\\", "/").rsplit("/", 1)[-1]
    return name.rsplit(".", 1)[0]


def _schemas(tasks: list[Task], context: EmitContext) -> list[_Schema]:
    seen: dict[str, _Schema] = {}
    for task in tasks:
        if task.template in seen:
            continue
        types = tuple(sorted((p.name, _parameter_type(context, task, p.name)) for p in task.parameters))
        seen[task.template] = _Schema(_kebab(task.task_type.removesuffix("Task")), task.motion_pattern, task.skill, types)
    return [seen[k] for k in sorted(seen)]


def _parameter_type(context: EmitContext, task: Task, name: str) -> str:
    typed = context.tasks.parameter_type(task.template, name)
    return typed.owl_class if typed is not None else ROOT_TYPE


def _action(schema: _Schema, n) -> dict:
    types = dict(schema.parameter_types)
    skill = n(schema.skill)
    if "target" in types:  # the task works on an object: it applies its skill to it
        parameters = [("?r", "robot"), ("?t", n(types.get("target", ROOT_TYPE)))]
        precondition = [f"(offers ?r {skill})"]
        effect = [f"(applied {skill} ?t)"]
    else:
        parameters = [
            ("?r", "robot"),
            ("?p", n(types.get("part", ROOT_TYPE))),
            ("?from", n(ROOT_TYPE)),
            ("?to", n(types.get("destination", ROOT_TYPE))),
        ]
        precondition = [f"(offers ?r {skill})", "(on ?p ?from)"]
        effect = ["(not (on ?p ?from))", "(on ?p ?to)"]
    return {"name": schema.name, "parameters": parameters, "precondition": precondition, "effect": effect}


def _object_classes(context: EmitContext) -> dict[str, str]:
    return {o.name: o.owl_class for o in context.tasks.objects}


def _type_hierarchy(context: EmitContext, classes: set[str]) -> list[tuple[str, str]]:
    """(child, parent) pairs from each class up to PhysicalObject."""
    chains = {t.owl_class: t.ancestors for t in context.tasks.objects + context.tasks.parameter_types}
    pairs: set[tuple[str, str]] = set()
    for owl_class in classes:
        chain = chains.get(owl_class, [owl_class, ROOT_TYPE])
        chain = chain[: chain.index(ROOT_TYPE) + 1] if ROOT_TYPE in chain else [owl_class, ROOT_TYPE]
        pairs |= set(zip(chain[:-1], chain[1:]))
    return sorted(pairs)


def _robot_offers(context: EmitContext, robot_id: str, skill: str) -> bool:
    robot = context.cell.robot(robot_id)
    offered = set(robot.skills)
    for device in robot.tools:
        offered |= set(context.cell.end_effector(device).skills)
    return skill.removesuffix("Skill") in {s.removesuffix("Skill") for s in offered}


BACKEND = PddlBackend()
