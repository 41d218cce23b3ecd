"""Knowledge-base figures, measured in one run (issue 5's targets, for people to read).

- classify the bundled 15-action control-cabinet demonstration in a fresh process:
  ontologies loaded, individuals asserted, HermiT run (its JVM start included);
- the cost per action: synthetic demonstrations of 15, 250 and 1,000 insertions
  classified the same way, and the slope between them;
- OWL -> PDDL at seed 002's size (46 objects, 112 ground atoms): a blocksworld problem
  of that size imported into OWL, then read back out as a planning model and written;
- the PDDL -> OWL -> PDDL round trip over the 25 IPC-style test instances;
- a shared quadstore: the same compile cold (empty store) and warm (ontologies parsed).
"""

from __future__ import annotations

import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from demo2prog.ir.geometry import Pose  # noqa: E402
from demo2prog.ir.segments import CompositeAction, Segments  # noqa: E402
from demo2prog.kb import KnowledgeBase, OntologySource, classify_actions, resolve_ontology  # noqa: E402

EXAMPLE = ROOT / "examples" / "control_cabinet"
FRESH_PROCESS = """
import sys, time
sys.path.insert(0, {root!r})
from demo2prog.pipeline import CompileOptions, compile_demo
result = compile_demo({demo!r}, {cell!r}, CompileOptions(targets=("pddl",)))
seconds = result.stage_seconds
print(len(result.segments.actions), seconds["ontologies"], seconds["kb"])
"""


def classify_bundled_demo() -> None:
    code = FRESH_PROCESS.format(root=str(ROOT), demo=str(EXAMPLE / "demo.mcap"), cell=str(EXAMPLE / "cell.yaml"))
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split() for _ in range(3)]
    actions, load, classify = min(runs, key=lambda r: float(r[1]) + float(r[2]))
    total = float(load) + float(classify)
    print(f"classify the bundled demo ({actions} actions, fresh process, best of 3): ontologies {float(load) * 1000:.0f} ms "
          f"+ individuals and HermiT {float(classify) * 1000:.0f} ms = {total:.2f} s (target < 1.5 s)")


def synthetic_classification(n_actions: int, seed: int = 7) -> float:
    """Seconds to assert and classify n insertions, end brackets and screwings."""
    rng = random.Random(seed)
    kb = KnowledgeBase([OntologySource(resolve_ontology("control_cabinet"), "benchmark")])
    start = time.perf_counter()
    for name, owl_class in (("rail", "DinRail"), ("tray", "Tray"), ("holder", "ToolHolder"), ("sd", "Screwdriver")):
        kb.add_object(name, owl_class)
    actions = []
    for i in range(n_actions):
        kind = rng.choice(["insert", "bracket", "screw"])
        part = f"p{i:04d}"
        if kind == "screw":
            kb.add_object(part, "Screw")
            actions.append(_action(f"a{i:04d}", "sd", "holder", [part], "SmallDiameter"))
        else:
            kb.add_object(part, "FeedThroughTerminalBlock" if kind == "insert" else "EndBracket")
            actions.append(_action(f"a{i:04d}", part, "rail", [], "Tripod"))
    segments = Segments("benchmark", 0, 0.3, [], actions)
    kb.add_actions(segments)
    classified = classify_actions(kb, segments, "hermit")
    seconds = time.perf_counter() - start
    assert len(classified.actions) == n_actions
    kb.close()
    return seconds


def _action(action_id: str, pick: str, place: str, acts_on: list[str], grasp: str) -> CompositeAction:
    return CompositeAction(action_id, "right", 0, 1, [], grasp, pick, None, place, acts_on, Pose(), Pose(), Pose())


def per_action_cost() -> None:
    sizes = [15, 250, 1000]
    seconds = {n: min(synthetic_classification(n) for _ in range(2)) for n in sizes}
    for n in sizes:
        print(f"  {n:5d} actions: {seconds[n]:.2f} s")
    slope = (seconds[1000] - seconds[15]) / (1000 - 15)
    print(f"cost per extra action (15 -> 1,000): {slope * 1000:.2f} ms (target < 2 ms)")


def blocks_problem(n_blocks: int, towers: int = 10, seed: int = 3) -> tuple[str, str, int]:
    """Blocksworld with n_blocks blocks in `towers` towers, rebuilt into as many others:
    the domain, the problem and its ground-atom count (init and goal)."""
    rng = random.Random(seed)
    domain = (ROOT / "tests" / "data" / "pddl" / "blocksworld" / "domain.pddl").read_text()
    blocks = [f"b{i:02d}" for i in range(n_blocks)]

    def stacks() -> list[str]:
        order = rng.sample(blocks, len(blocks))
        cuts = sorted(rng.sample(range(1, len(blocks)), towers - 1))
        atoms = []
        for tower in (order[a:b] for a, b in zip([0, *cuts], [*cuts, len(blocks)])):
            atoms += [f"(ontable {tower[0]})", f"(clear {tower[-1]})"] + [f"(on {top} {below})" for below, top in zip(tower, tower[1:])]
        return atoms

    init, goal = stacks() + ["(handempty)"], stacks()
    problem = f"(define (problem blocks-bench) (:domain blocksworld) (:objects {' '.join(blocks)} - block) (:init {' '.join(init)}) (:goal (and {' '.join(goal)})))"
    return domain, problem, len(init) + len(goal)


def owl_to_pddl() -> None:
    from demo2prog.backends.base import render
    from demo2prog.planning.pddl_to_owl import ROUND_TRIP_TEMPLATE, import_pddl
    from demo2prog.planning.template import atom_text, render_problem

    domain, problem, atoms = blocks_problem(46)
    imported = import_pddl(domain, problem)  # warm up parsers and owlready2
    timings = {"import": [], "export": []}
    for _ in range(5):
        start = time.perf_counter()
        imported = import_pddl(domain, problem)
        timings["import"].append(time.perf_counter() - start)
        start = time.perf_counter()
        model = imported.model()
        render("pddl/domain.pddl.j2", header="benchmark", model=model, atom_text=atom_text)
        render_problem(ROUND_TRIP_TEMPLATE, model)
        timings["export"].append(time.perf_counter() - start)
    print(f"OWL -> PDDL, {len(model.objects)} objects, {atoms} ground atoms: {min(timings['export']) * 1000:.1f} ms "
          f"(target < 50 ms; seed 002: 387 ms); PDDL -> OWL: {min(timings['import']) * 1000:.1f} ms (best of 5)")


def ipc_round_trips() -> None:
    sys.path.insert(0, str(ROOT / "tests"))
    from pddl_instances import ipc_instances

    from demo2prog.planning.pddl_to_owl import round_trip

    instances = ipc_instances()
    start = time.perf_counter()
    for _, domain, problem in instances:
        round_trip(domain, problem)
    seconds = time.perf_counter() - start
    domains = len({name.split("-")[0] for name, _, _ in instances})
    print(f"PDDL -> OWL -> PDDL for {len(instances)} IPC-style instances ({domains} domains): {seconds:.2f} s, "
          f"{seconds / len(instances) * 1000:.0f} ms each")


def shared_store() -> None:
    from demo2prog.pipeline import CompileOptions, compile_demo

    with tempfile.TemporaryDirectory() as folder:
        store = str(Path(folder) / "kb.sqlite3")
        compile_demo(str(EXAMPLE / "demo.mcap"), str(EXAMPLE / "cell.yaml"), CompileOptions(targets=("pddl",)))  # warm the JVM's disk cache
        memory = compile_demo(str(EXAMPLE / "demo.mcap"), str(EXAMPLE / "cell.yaml"), CompileOptions(targets=("pddl",))).stage_seconds
        cold = compile_demo(str(EXAMPLE / "demo.mcap"), str(EXAMPLE / "cell.yaml"), CompileOptions(targets=("pddl",), kb_store=store)).stage_seconds
        warm = compile_demo(str(EXAMPLE / "demo.mcap"), str(EXAMPLE / "cell.yaml"), CompileOptions(targets=("pddl",), kb_store=store)).stage_seconds
        size = Path(store).stat().st_size
    for label, seconds in (("in memory", memory), ("store, cold", cold), ("store, warm", warm)):
        print(f"  {label:12}: ontologies {seconds['ontologies'] * 1000:6.1f} ms, kb {seconds['kb'] * 1000:6.1f} ms, tasks {seconds['tasks'] * 1000:6.1f} ms")
    print(f"shared store: {size / 1024:.0f} KiB after one demonstration")


def main() -> None:
    classify_bundled_demo()
    per_action_cost()
    owl_to_pddl()
    ipc_round_trips()
    shared_store()


if __name__ == "__main__":
    main()
