"""PDDL backend: the planning model the knowledge base gave (OWL to PDDL, seed 002 §3.2.1).

The domain is written with templates/pddl/domain.pddl.j2; the problem with the problem
template templates/pddl/problem.pddl.tpl, whose commands ({{individualTypes}},
{{predicates graph=":goal"}}, ...) are filled from the model's named graphs. The names
were made PDDL-safe when the model was read out of the KB (planning/owl_to_pddl.py).
"""

from __future__ import annotations

from demo2prog.backends.base import EmitContext, render
from demo2prog.backends.mangle import quote_comment
from demo2prog.planning.template import atom_text, render_problem
from demo2prog.resources import templates_dir

PROBLEM_TEMPLATE = "pddl/problem.pddl.tpl"


class PddlBackend:
    name = "pddl"
    controllers = ()
    synchronises_arms = True  # can it write the synchronised programs of a dual-arm cell
    capabilities = None  # task level: written from the planning model, not from program instructions

    def emit(self, context: EmitContext) -> dict[str, str]:
        model = context.tasks.planning
        header = quote_comment(context.header)
        template = (templates_dir() / PROBLEM_TEMPLATE).read_text(encoding="utf-8")
        return {
            "pddl/domain.pddl": render("pddl/domain.pddl.j2", header=header, model=model, atom_text=atom_text),
            "pddl/problem.pddl": f"; {header}\n" + render_problem(template, model),
        }


BACKEND = PddlBackend()
