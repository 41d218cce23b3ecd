"""The bundled example end to end: every action recognised with the labelled class."""

from __future__ import annotations


def _best_label(action, labels):
    def overlap(label):
        return max(0, min(action.end_ns, label.end_ns) - max(action.start_ns, label.start_ns))

    return max(labels, key=overlap)


def test_actions_have_the_labelled_classes_and_objects(compiled, scenario):
    labels = [l for l in compiled.recording.labels if l.level == "action"]
    steps = {id(l): s for l, s in zip(labels, scenario.steps)}
    classified = compiled.actions.actions
    assert len(classified) == len(labels)
    matched = set()
    for item in classified:
        label = _best_label(item.action, labels)
        matched.add(id(label))
        assert item.owl_class == label.label, item.action.id
        assert item.action.hand == label.hand
        step = steps[id(label)]
        assert item.action.pick_object == step.obj
    assert len(matched) == len(labels)  # one action per label, none twice
    counts = {c: sum(1 for a in classified if a.owl_class == c) for c in ("InsertTerminalBlock", "ScrewTighten", "PickAndPlace")}
    assert counts == {"InsertTerminalBlock": 8, "ScrewTighten": 4, "PickAndPlace": 3}


def test_each_action_becomes_one_task_on_a_capable_robot(compiled):
    assert [t.action_id for t in compiled.tasks.tasks] == [a.action.id for a in compiled.actions.actions]
    assert not compiled.warnings
