"""Hostile names cannot change the exported mechanism: the MJCF is well-formed and holds exactly
the spec's bodies, whatever the mechanism name, labels, point, body and design-variable names hold.

Before the fix, a mechanism name ``x --> <worldbody><body name="evil">...`` closed the header
comment and MuJoCo loaded the extra body; a BEL or NUL in a name made the file ill-formed XML.
"""

from __future__ import annotations

import json
import unicodedata
import urllib.parse
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from natsynth.mjcf_export import ExportError, export_mjcf
from natsynth.mjcf_export.names import escape
from natsynth.mjcf_export.text import comment, escape_text
from natsynth.synth.core.model import Model
from natsynth.synth.spec.load import solver_options
from natsynth.synth.synthesis import load_spec, synthesize

INJECT = '<worldbody><body name="evil"><freejoint/><geom size="1"/></body></worldbody>'
NAME = f"wiper --> {INJECT} <!-- ]]> & ' \" ünïcødé →"
# spec name -> hostile name (every kind of user text that reaches the file)
POINTS = {"A": "<!--A", "B": "B\"'&", "1": '<body name="evil">', "2": "]]>2 -->"}
DESIGN = {"LA": "LA-->", "L12": "<!--L12", "L2B": "L2B&amp;'\""}
BODIES = {"crank": f"crank --> {INJECT} <!--", "coupler": '<body name="evil">', "rocker_B": "r'o\"c&k]]>-"}
LABELS = {"crank": f"crank{INJECT}-->", "coupler": "--><!--", "rocker": "rocker-", "crank_angle": "a]]>",
          "rocker_angle": "b&c", "alignment": "<!-- x -->"}
# the same names as MJCF names: whitespace and % percent-encoded, everything else verbatim
MJCF_BODIES = {"crank%20-->%20<worldbody><body%20name=\"evil\"><freejoint/><geom%20size=\"1\"/></body>"
               "</worldbody>%20<!--", '<body%20name="evil">', "r'o\"c&k]]>-"}


def q(s: str) -> str:
    """A TOML basic string (JSON's escapes are TOML's)."""
    return json.dumps(s, ensure_ascii=False)


def hostile_spec(bodies: bool) -> str:
    """examples/wiper_linkage1.toml with every name replaced by a hostile one."""
    p, d, lb = POINTS, DESIGN, LABELS
    text = f"""
[mechanism]
name = {q(NAME)}
dim = 2
precision_points = ["1", "2"]

[points.{q(p["A"])}]
fixed = [0.0, 0.0]
[points.{q(p["B"])}]
fixed = [36.0, 3.0]
[points.{q(p["1"])}]
initial = {{ "1" = [3.0, 0.0], "2" = [-3.0, 0.0] }}
[points.{q(p["2"])}]
initial = {{ "1" = [41.0, 0.0], "2" = [31.0, 0.0] }}

[design]
{q(d["LA"])} = {{ value = 3.0 }}
{q(d["L12"])} = {{ value = 36.0 }}
{q(d["L2B"])} = {{ value = 5.0 }}

[[constraint]]
kind = "distance"
label = {q(lb["crank"])}
points = [{q(p["A"])}, {q(p["1"])}]
length = {q(d["LA"])}
[[constraint]]
kind = "distance"
label = {q(lb["coupler"])}
points = [{q(p["1"])}, {q(p["2"])}]
length = {q(d["L12"])}
[[constraint]]
kind = "distance"
label = {q(lb["rocker"])}
points = [{q(p["2"])}, {q(p["B"])}]
length = {q(d["L2B"])}
[[constraint]]
kind = "angle2d"
label = {q(lb["crank_angle"])}
point = {q(p["1"])}
origin = {q(p["A"])}
length = {q(d["LA"])}
angle_deg = {{ "1" = 0.0, "2" = 180.0 }}
[[constraint]]
kind = "angle2d"
label = {q(lb["rocker_angle"])}
point = {q(p["2"])}
origin = {q(p["B"])}
length = {q(d["L2B"])}
angle_deg = {{ "1" = -40.0, "2" = -140.0 }}
[[constraint]]
kind = "cross2d"
label = {q(lb["alignment"])}
points = [{q(p["A"])}, {q(p["2"] + "@1")}, {q(p["2"] + "@2")}]
value = 0.0

[solver]
method = "gn"
step_fraction = 0.1
line_search_points = 10

[drive]
kind = "crank"
pivot = {q(p["A"])}
point = {q(p["1"])}
range_deg = [0.0, 360.0]

[[output]]
name = {q("out -->" + INJECT)}
kind = "angle"
segment = [{q(p["B"])}, {q(p["2"])}]
"""
    if bodies:
        b = BODIES
        text += f"""
[[body]]
name = {q(b["crank"])}
points = [{q(p["A"])}, {q(p["1"])}]
[[body]]
name = {q(b["coupler"])}
points = [{q(p["1"])}, {q(p["2"])}]
[[body]]
name = {q(b["rocker_B"])}
points = [{q(p["B"])}, {q(p["2"])}]
"""
    return text


def parse(xml: str) -> ET.Element:
    """Parse keeping comments (to look at what they say)."""
    return ET.fromstring(xml, parser=ET.XMLParser(target=ET.TreeBuilder(insert_comments=True)))


def names(m: mujoco.MjModel, obj: mujoco.mjtObj, n: int) -> list[str]:
    return [mujoco.mj_id2name(m, obj, i) or "" for i in range(n)]


@pytest.mark.parametrize("bodies", [True, False], ids=["bodies", "rods-from-labels"])
def test_hostile_names_do_not_change_the_model(tmp_path: Path, bodies: bool) -> None:
    spec = tmp_path / "hostile.toml"
    spec.write_text(hostile_spec(bodies), encoding="utf-8")
    model = load_spec(spec)
    res = synthesize(model, **solver_options(model))
    assert res.accepted, res.message
    xml = export_mjcf(model, res.design, res.coordinates["1"])
    root = parse(xml)  # well-formed
    assert [el.tag for el in root.iter() if el.tag == "worldbody"] == ["worldbody"]
    assert not any(el.get("name") == "evil" for el in root.iter())
    path = tmp_path / "m.xml"
    path.write_text(xml, encoding="utf-8")
    m = mujoco.MjModel.from_xml_path(str(path))
    got = set(names(m, mujoco.mjtObj.mjOBJ_BODY, m.nbody))
    if bodies:
        assert got == {"world"} | MJCF_BODIES
    else:  # no [[body]]: one rod per distance constraint, named by its label
        assert got == {"world", "crank<worldbody><body%20name=\"evil\"><freejoint/><geom%20size=\"1\"/></body>"
                       "</worldbody>-->", "--><!--", "rocker-"}
    assert m.njnt == 3 and m.ngeom > 0 and "evil" not in names(m, mujoco.mjtObj.mjOBJ_GEOM, m.ngeom)
    sites = set(names(m, mujoco.mjtObj.mjOBJ_SITE, m.nsite))
    assert {"<!--A", "B\"'&", '<body%20name="evil">', "]]>2%20-->"} <= sites
    md = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TEXT, "natsynth:mechanism")
    a, n = m.text_adr[md], m.text_size[md]
    assert bytes(m.text_data[a:a + n - 1]).decode() == NAME  # no % or control character: verbatim
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TUPLE, "natsynth:output:out -->" + INJECT) >= 0
    comments = [c for c in root.iter() if c.tag is ET.Comment]
    assert comments and all("--" not in c.text for c in comments)
    assert any("->" in c.text and NAME[:5] in c.text for c in comments)  # the header, dashes split


def control_model(point: str, body: str, label: str, mech: str) -> tuple[Model, dict, dict]:
    """A four-bar built in Python (the spec loader may refuse control characters)."""
    pose = {"A": [0.0, 0.0], point: [1.0, 2.0], "2": [4.0, 3.0], "B": [5.0, 0.0]}
    m = Model(2, ["1"], name=mech)
    m.point("A", fixed=pose["A"])
    m.point("B", fixed=pose["B"])
    m.point(point, initial=pose[point])
    m.point("2", initial=pose["2"])
    for a, b, lab in (("A", point, label), (point, "2", "coupler"), ("2", "B", "rocker")):
        m.add("distance", points=[a, b], length=float(np.linalg.norm(np.subtract(pose[a], pose[b]))), label=lab)
    # a constraint between two bodies that MuJoCo cannot hold: listed (escaped) with strict=False
    m.add("cross2d", points=["A", point, "B"], value=-10.0, label=label + " lost")
    m.meta = {"body": [{"name": body, "points": ["A", point]}, {"name": "coupler", "points": [point, "2"]},
                       {"name": "rocker", "points": ["2", "B"]}],
              "drive": {"kind": "crank", "pivot": "A", "point": point}}
    return m, {}, pose


def mjcf_form(text: str) -> str:
    """The expected MJCF name, written out independently of mjcf_export.names: whitespace, % and
    characters XML cannot hold or that are invisible become %XX per UTF-8 byte."""
    def enc(c: str) -> bool:
        return c.isspace() or c == "%" or unicodedata.category(c) in ("Cc", "Cs") or c in "\ufffe\uffff"
    return "".join("".join(f"%{b:02X}" for b in c.encode("utf-8", "surrogatepass")) if enc(c) else c
                   for c in text)


# the loader may refuse some of these: the exporter is tested directly on a Model built in Python
@pytest.mark.parametrize("ch", ["\x07", "\x00", "\x1b", "\x7f", "\x85", "\ufffe", "\ud800", "\n", "\t",
                                INJECT, "-->", "]]>", "&amp;\"'", "%41"])
def test_control_characters_give_a_well_formed_file(tmp_path: Path, ch: str,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    # synth.core.model refuses such names; the exporter must stay safe if a caller gets past that check
    monkeypatch.setattr("natsynth.synth.core.model.check_name", lambda name, *a, **k: name)
    model, design, pose = control_model(f"P{ch}1", f"crank{ch}", f"drive arm{ch}-->", f"mech{ch}--")
    try:
        xml = export_mjcf(model, design, pose, check_pose=False, strict=False)
    except ExportError as e:  # acceptable, if it is one clean line
        assert "\n" not in str(e)
        return
    ET.fromstring(xml)
    path = tmp_path / "m.xml"
    path.write_bytes(xml.encode("utf-8"))  # no lone surrogate reached the text
    m = mujoco.MjModel.from_xml_path(str(path))
    code = mjcf_form(ch)
    assert m.site(f"P{code}1").id >= 0 and m.body(f"crank{code}").id > 0
    assert m.nbody == 4
    t = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TEXT, "natsynth:unrepresented")
    text = bytes(m.text_data[m.text_adr[t]:m.text_adr[t] + m.text_size[t] - 1]).decode()
    assert text == f"drive%20arm{code}-->%20lost"


# -- the escaping functions themselves -------------------------------------------------------------
@given(st.text())
def test_comment_text_stays_one_comment(s: str) -> None:
    doc = parse(f"<r><!--{comment(s)}--><a/></r>")
    assert [c.tag for c in doc] == [ET.Comment, "a"]  # one comment, then the element: nothing leaked
    assert "--" not in comment(s) and not comment(s).endswith("-")


@given(st.text())
def test_names_are_reversible_and_xml_safe(s: str) -> None:
    e = escape(s)
    assert not any(c.isspace() for c in e)
    e.encode("utf-8")  # no lone surrogate left
    assert ET.fromstring(ET.tostring(ET.Element("r", a=e), encoding="unicode")).get("a") == e
    if s:
        assert urllib.parse.unquote(e, errors="surrogatepass") == s
    t = escape_text(s)
    assert urllib.parse.unquote(t, errors="surrogatepass") == s
    assert not any(ord(c) < 0x20 or 0x7F <= ord(c) <= 0x9F for c in t)


def test_comment_examples() -> None:
    assert comment("a-->b") == "a- ->b"
    assert comment("---") == "- - - "
    assert comment("x\x07y\x00") == "x\\x07y\\x00"
    assert comment("plain text: kept") == "plain text: kept"
