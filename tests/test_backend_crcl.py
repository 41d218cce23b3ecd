"""CRCL backend: JSON that mirrors CRCLProgramInstance.xsd and converts to valid XML.

The schemas in tests/data/crcl/ are NIST's CRCL schemas (public domain), byte-identical
copies, so the XML is validated without network access.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import xmlschema

from demo2prog.backends.base import EmitContext, number
from demo2prog.backends.crcl import BACKEND, json_to_xml
from demo2prog.backends.mangle import unescape
from demo2prog.cell import load_cell
from demo2prog.ir.geometry import Pose
from demo2prog.ir.program import (
    AwaitTurn,
    GripperClose,
    GripperOpen,
    HandOver,
    AbsJointMove,
    JointMove,
    LinearMove,
    Program,
    Programs,
    SetOutput,
    SetPayload,
    SourceRef,
    Target,
    ToolFrame,
    WaitTime,
    WorkObject,
)
from demo2prog.ir.tasks import Tasks

ROOT = Path(__file__).resolve().parents[1]
CELL = ROOT / "examples" / "control_cabinet" / "cell.yaml"
SCHEMA = Path(__file__).resolve().parent / "data" / "crcl" / "CRCLProgramInstance.xsd"
XSI_TYPE = "{http://www.w3.org/2001/XMLSchema-instance}type"
NAMES = ["control_cabinet_ur5e", "control_cabinet_irb120"]


@pytest.fixture(scope="module")
def schema() -> xmlschema.XMLSchema:
    return xmlschema.XMLSchema(str(SCHEMA))


@pytest.fixture(scope="module")
def synth_compiled(compiled):
    """The bundled example, compiled once for the whole session (conftest.py)."""
    return compiled


def documents(synth_compiled, name: str) -> tuple[dict, str]:
    return json.loads(synth_compiled.artifacts[f"crcl/{name}.json"]), synth_compiled.artifacts[f"crcl/{name}.xml"]


def program_of(synth_compiled, name: str) -> Program:
    return next(p for p in synth_compiled.programs.programs if p.name.replace("-", "_") == name)


def without_comment(xml: str) -> str:
    return "\n".join(line for line in xml.splitlines() if not line.startswith("<!--")) + "\n"


def source_map(s: SourceRef) -> str:
    return f"{s.segment} {number(s.start_s, 2)}-{number(s.end_s, 2)}s {s.task}"


def context_for(program: Program, **options: str) -> EmitContext:
    cell = load_cell(str(CELL))
    return EmitContext("hand.mcap", cell, Programs("hand.mcap", cell.name, [program]), Tasks("hand.mcap", 0), dict(options))


# ------------------------------------------------------------------ the synth_compiled programs


def test_one_program_per_robot_of_any_controller(synth_compiled):
    crcl = [path for path in synth_compiled.artifacts if path.startswith("crcl/")]
    assert sorted(crcl) == sorted(f"crcl/{n}.{ext}" for n in NAMES for ext in ("json", "xml"))


@pytest.mark.parametrize("name", NAMES)
def test_xml_is_the_json_converted_and_valid(synth_compiled, schema, name):
    data, xml = documents(synth_compiled, name)
    assert without_comment(xml) == json_to_xml(data)
    schema.validate(xml)


@pytest.mark.parametrize("name", NAMES)
def test_commands_one_to_one_with_consecutive_ids(synth_compiled, name):
    data, xml = documents(synth_compiled, name)
    program = data["CRCLProgram"]
    root = ET.fromstring(xml)
    commands = root.findall("MiddleCommand")
    assert len(commands) == len(program["MiddleCommand"])
    assert [c.get(XSI_TYPE) for c in commands] == [c["xsi:type"] for c in program["MiddleCommand"]]
    ids = [int(root.find("InitCanon/CommandID").text)] + [int(c.find("CommandID").text) for c in commands]
    ids.append(int(root.find("EndCanon/CommandID").text))
    assert ids == list(range(1, len(commands) + 3))
    assert [c["CommandID"] for c in program["MiddleCommand"]] == ids[1:-1]
    assert [c["xsi:type"] for c in program["MiddleCommand"][:2]] == ["SetLengthUnitsType", "SetAngleUnitsType"]
    assert [c["UnitName"] for c in program["MiddleCommand"][:2]] == ["meter", "radian"]


@pytest.mark.parametrize("name", NAMES)
def test_each_instruction_translates_with_its_source(synth_compiled, name):
    program = program_of(synth_compiled, name)
    commands = json.loads(synth_compiled.artifacts[f"crcl/{name}.json"])["CRCLProgram"]["MiddleCommand"][2:]
    kinds = {
        AbsJointMove: "ActuateJointsType",
        JointMove: "MoveToType",
        LinearMove: "MoveToType",
        GripperOpen: "SetEndEffectorType",
        GripperClose: "SetEndEffectorType",
        WaitTime: "DwellType",
        SetPayload: "MessageType",
        SetOutput: "MessageType",
        HandOver: "MessageType",
        AwaitTurn: "MessageType",
    }
    wobjs = {w.name: w.pose for w in program.wobjs}
    speed = None
    remaining = iter(commands)
    for instruction in program.instructions:
        command = next(remaining)
        if isinstance(instruction, (JointMove, LinearMove)) and instruction.tcp_speed != speed:
            assert command["xsi:type"] == "SetTransSpeedType"
            assert command["TransSpeed"] == {"xsi:type": "TransSpeedAbsoluteType", "Setting": instruction.tcp_speed}
            assert command["Name"] == source_map(instruction.source)
            speed = instruction.tcp_speed
            command = next(remaining)
        assert command["xsi:type"] == kinds[type(instruction)]
        assert command["Name"] == source_map(instruction.source)
        if isinstance(instruction, (JointMove, LinearMove)):
            assert command["MoveStraight"] is isinstance(instruction, LinearMove)
            target = program.target(instruction.target)
            expected = wobjs[target.wobj].compose(target.pose).matrix()
            end = command["EndPosition"]
            np.testing.assert_allclose([end["Point"][k] for k in "XYZ"], expected[:3, 3], atol=1e-6)
            np.testing.assert_allclose([end["XAxis"][k] for k in "IJK"], expected[:3, 0], atol=1e-6)
            np.testing.assert_allclose([end["ZAxis"][k] for k in "IJK"], expected[:3, 2], atol=1e-6)
        if isinstance(instruction, AbsJointMove):
            joints = command["ActuateJoint"]
            assert [j["JointNumber"] for j in joints] == list(range(1, len(instruction.joints) + 1))
            np.testing.assert_allclose([j["JointPosition"] for j in joints], instruction.joints, atol=1e-6)
            assert {j["JointDetails"]["JointSpeed"] for j in joints} == {instruction.joint_speed}
        if isinstance(instruction, WaitTime):
            assert command["DwellTime"] == instruction.seconds
    assert next(remaining, None) is None


def test_base_frame_of_the_abb_robot(synth_compiled):
    """The IRB 120 stands turned 180 degrees; its targets are in its own base frame, not the world's."""
    data, _ = documents(synth_compiled, "control_cabinet_irb120")
    first_move = next(c for c in data["CRCLProgram"]["MiddleCommand"] if c["xsi:type"] == "MoveToType")
    assert first_move["EndPosition"] == {
        "Point": {"X": 0.5, "Y": 0.18, "Z": 0.0715},
        "XAxis": {"I": -1, "J": 0, "K": 0},
        "ZAxis": {"I": 0, "J": 0, "K": -1},
    }


def test_gripper_settings(synth_compiled):
    program = program_of(synth_compiled, "control_cabinet_ur5e")
    data, _ = documents(synth_compiled, "control_cabinet_ur5e")
    settings = [c["Setting"] for c in data["CRCLProgram"]["MiddleCommand"] if c["xsi:type"] == "SetEndEffectorType"]
    grippers = [i for i in program.instructions if isinstance(i, (GripperOpen, GripperClose))]
    expected = [1 if isinstance(i, GripperOpen) else round(i.width / 0.085, 4) for i in grippers]
    assert settings == expected
    assert 0 < min(settings) < 0.2


def test_deterministic_and_xml_only_on_request(synth_compiled):
    context = EmitContext(synth_compiled.programs.source, load_cell(str(CELL)), synth_compiled.programs, synth_compiled.tasks, {"crcl_xml": "True"})
    first, second = BACKEND.emit(context), BACKEND.emit(context)
    assert first == second
    for text in first.values():
        assert str(ROOT) not in text and "/tmp" not in text
    context.options = {"crcl_xml": "False"}
    assert sorted(BACKEND.emit(context)) == sorted(f"crcl/{n}.json" for n in NAMES)


# ------------------------------------------------------------------ the conversion and odd names


def test_json_to_xml_rules():
    data = {
        "CRCLProgram": {
            "Name": "a < b & c",
            "InitCanon": {"CommandID": 1},
            "MiddleCommand": [
                {"xsi:type": "MoveToType", "CommandID": 2, "MoveStraight": True, "EndPosition": {"Point": {"X": 1e-05, "Y": -0.5, "Z": 2}}},
                {"xsi:type": "GetStatusType", "CommandID": 3},
            ],
            "EndCanon": {"CommandID": 4},
        }
    }
    assert json_to_xml(data) == "\n".join(
        [
            '<?xml version="1.0" encoding="UTF-8"?>',
            '<CRCLProgram xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">',
            "  <Name>a &lt; b &amp; c</Name>",
            "  <InitCanon>",
            "    <CommandID>1</CommandID>",
            "  </InitCanon>",
            '  <MiddleCommand xsi:type="MoveToType">',
            "    <CommandID>2</CommandID>",
            "    <MoveStraight>true</MoveStraight>",
            "    <EndPosition>",
            "      <Point>",
            "        <X>0.00001</X>",
            "        <Y>-0.5</Y>",
            "        <Z>2</Z>",
            "      </Point>",
            "    </EndPosition>",
            "  </MiddleCommand>",
            '  <MiddleCommand xsi:type="GetStatusType">',
            "    <CommandID>3</CommandID>",
            "  </MiddleCommand>",
            "  <EndCanon>",
            "    <CommandID>4</CommandID>",
            "  </EndCanon>",
            "</CRCLProgram>",
            "",
        ]
    )
    with pytest.raises(ValueError):
        json_to_xml({"a": 1, "b": 2})
    with pytest.raises(ValueError):
        json_to_xml({"CRCLProgram": {"bad name": 1}})


def test_hostile_names_stay_data(schema):
    source = SourceRef('a"]]><x/>\x01', "t<1>", 0.5, 1.25)
    program = Program(
        name='evil</Name><EndCanon/>"\nprog',
        robot="r",
        controller="kuka",
        base=Pose(),
        home=(0.0,) * 6,
        tools=[ToolFrame("tool_x", "gripper", Pose((0.0, 0.0, 0.1)), 1.0, (0.0, 0.0, 0.05))],
        wobjs=[WorkObject("w<&>", "o", Pose((0.3, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0)))],
        targets=[Target("t&1", "w<&>", Pose((0.0, 0.0, 0.1), (1.0, 0.0, 0.0, 0.0)))],
        instructions=[
            LinearMove("t&1", "tool_x", 0.1, 0.0, source),
            SetOutput("sig\n</Message>", True, source),
            GripperClose("no such gripper", 0.01, 10.0, 0.2, source),
            WaitTime(0.25, source),
        ],
    )
    files = BACKEND.emit(context_for(program, crcl_xml="True"))
    assert sorted(files) == ["crcl/evil_Name_EndCanon_prog.json", "crcl/evil_Name_EndCanon_prog.xml"]
    xml = files["crcl/evil_Name_EndCanon_prog.xml"]
    schema.validate(xml)
    root = ET.fromstring(xml)
    assert root.find("Name").text == 'evil</Name><EndCanon/>"\\nprog'  # escaped, so it reads back
    assert unescape(root.find("Name").text) == program.name
    assert root.find("MiddleCommand[3]/Name").text == 'a"]]><x/>\\x01 0.5-1.25s t<1>'
    assert root.find("MiddleCommand[5]/Message").text == "digital output sig\\n</Message>: on"
    assert root.find("MiddleCommand[6]/Setting").text == "0"  # unknown gripper: closed
    assert len(root.findall("MiddleCommand")) == 2 + 1 + 1 + 1 + 1 + 1  # units, speed, move, message, gripper, dwell
