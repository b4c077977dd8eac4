"""The spec's contact selection, actuator globs and package paths on small synthetic models."""

import logging
import textwrap

import numpy as np
import pytest
from pydrake.geometry import Role, Sphere

from hydroilqr.core.errors import InputError
from hydroilqr.tasks.spec import dynamics_from_spec, problem_from_spec, read_spec

# A welded base box and a two-link arm whose second link's box reaches 5 mm into the base's box
# (base spans x in [-0.1, 0.1], l2 spans [0.095, 0.195]); l1 is adjacent to both, so Drake
# filters base-l1 and l1-l2 by itself, but base-l2 can touch.
CHAIN_URDF = """<?xml version="1.0"?>
<robot name="chain">
  <link name="base">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <collision><geometry><box size="0.2 0.2 0.05"/></geometry></collision>
  </link>
  <link name="l1">
    <inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0"
      iyz="0"/></inertial>
    <collision><origin xyz="0 0 0.2"/><geometry><sphere radius="0.01"/></geometry></collision>
  </link>
  <link name="l2">
    <inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0"
      iyz="0"/></inertial>
    <collision><origin xyz="0.045 0 0"/><geometry><box size="0.1 0.05 0.05"/></geometry>
    </collision>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0.05 0 0"/><axis xyz="0 0 1"/><limit effort="7" lower="-3" upper="3"
    velocity="9"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.05 0 0"/><axis xyz="0 0 1"/></joint>
</robot>
"""


def write_chain(tmp_path, rest="", model_extra="", actuators='[[model.actuators]]\njoint = "*"\n'):
    (tmp_path / "chain.urdf").write_text(CHAIN_URDF)
    spec = tmp_path / "chain.toml"
    spec.write_text(textwrap.dedent("""\
        [model]
        files = ["chain.urdf"]
        welds = [{ frame = "base", xyz = [0, 0, 0.5] }]
        time_step = 0.01
        """) + model_extra + "\n" + actuators + "\n" + rest + textwrap.dedent("""
        [problem]
        horizon = 5
        x0 = [0, 0, 0, 0]
        Q = 1
        Qf = 1
        """))
    return spec


def proximity_geometries(dynamics, body):
    plant, inspector = dynamics.plant, dynamics.scene_graph.model_inspector()
    return [g for g in plant.GetCollisionGeometriesForBody(plant.GetBodyByName(body))
            if inspector.GetProximityProperties(g) is not None]


def candidate_bodies(dynamics):
    plant, inspector = dynamics.plant, dynamics.scene_graph.model_inspector()
    name = lambda g: plant.GetBodyFromFrameId(inspector.GetFrameId(g)).name()  # noqa: E731
    return {tuple(sorted((name(a), name(b)))) for a, b in inspector.GetCollisionCandidates()}


def test_a_self_overlap_at_x0_names_both_bodies_the_depth_and_the_keys(tmp_path):
    spec = read_spec(write_chain(tmp_path, "[contact]\ncompliance = 'compliant'\n"))
    with pytest.raises(InputError) as err:
        problem_from_spec(spec)
    text = str(err.value)
    for words in ("'base' and 'l2'", "5.0 mm", "[[contact.exclude]]", "[model] srdf",
                  "contact = false"):
        assert words in text, text
    assert "\n" not in text


@pytest.mark.parametrize("rest", [
    "[contact]\n[[contact.exclude]]\nbodies = ['base', 'l2']\n",
    "[contact]\n[[contact.exclude]]\nbodies = ['base', 'l*']\n",
    "[[contact.bodies]]\nbody = 'l2'\ncontact = false\n",
])
def test_exclusion_or_leaving_contact_removes_the_pair(tmp_path, rest):
    spec = read_spec(write_chain(tmp_path, rest))
    problem, _ = problem_from_spec(spec)  # no overlap left to refuse
    assert ("base", "l2") not in candidate_bodies(problem.dynamics)
    out = "contact = false" in rest
    assert bool(proximity_geometries(problem.dynamics, "l2")) is not out


def test_an_srdf_disables_its_pairs_and_skips_links_the_model_lacks(tmp_path, caplog):
    (tmp_path / "chain.srdf").write_text(
        '<robot name="chain"><disable_collisions link1="base" link2="l2" reason="Never"/>'
        '<disable_collisions link1="l2" link2="camera" reason="Never"/></robot>')
    spec = read_spec(write_chain(tmp_path, "[contact]\n", model_extra='srdf = ["chain.srdf"]\n'))
    with caplog.at_level(logging.INFO, logger="hydroilqr"):
        problem, _ = problem_from_spec(spec)
    assert ("base", "l2") not in candidate_bodies(problem.dynamics)
    assert "camera" in caplog.text
    (tmp_path / "chain.srdf").write_text('<robot><disable_collisions link1="base"/></robot>')
    with pytest.raises(InputError, match="link1 and link2"):
        problem_from_spec(read_spec(write_chain(tmp_path, "[contact]\n",
                                                model_extra='srdf = ["chain.srdf"]\n')))


def test_later_body_entries_override_earlier_ones_and_take_globs(tmp_path):
    rest = ("[[contact.bodies]]\nbody = '*'\ncontact = false\n"
            "[[contact.bodies]]\nbody = 'l2'\ncompliance = 'rigid'\n")
    dynamics = dynamics_from_spec(read_spec(write_chain(tmp_path, rest)))
    assert not proximity_geometries(dynamics, "base")
    assert not proximity_geometries(dynamics, "l1")
    (geometry,) = proximity_geometries(dynamics, "l2")
    props = dynamics.scene_graph.model_inspector().GetProximityProperties(geometry)
    assert not props.HasProperty("hydroelastic", "hydroelastic_modulus")  # rigid


def test_a_contact_proxy_replaces_the_bodys_collision_geometry(tmp_path):
    rest = ("[contact]\n[[contact.bodies]]\nbody = 'l2'\nshape = 'sphere'\nsize = [0.02]\n"
            "xyz = [0.15, 0, 0]\n")
    problem, _ = problem_from_spec(read_spec(write_chain(tmp_path, rest)))  # no overlap left
    dynamics = problem.dynamics
    (geometry,) = proximity_geometries(dynamics, "l2")
    inspector = dynamics.scene_graph.model_inspector()
    assert isinstance(inspector.GetShape(geometry), Sphere)
    assert np.allclose(inspector.GetPoseInFrame(geometry).translation(), [0.15, 0, 0])
    assert inspector.GetProperties(geometry, Role.kProximity).HasProperty(
        "hydroelastic", "compliance_type")


def test_rigid_pairs_that_can_touch_are_refused_at_build_naming_bodies_and_keys(tmp_path):
    with pytest.raises(InputError) as err:
        dynamics_from_spec(read_spec(write_chain(tmp_path, "[contact]\ncompliance = 'rigid'\n")))
    text = str(err.value)
    for words in ("'base' and 'l2'", "both rigid", "[[contact.bodies]]", "[[contact.exclude]]"):
        assert words in text, text
    # Excluding the pair is enough.
    rest = "[contact]\ncompliance = 'rigid'\n[[contact.exclude]]\nbodies = ['base', 'l2']\n"
    dynamics_from_spec(read_spec(write_chain(tmp_path, rest)))


@pytest.mark.parametrize(("rest", "words"), [
    ("[[contact.bodies]]\nbody = 'x*'\ncontact = false\n", ["'x*'", "matches no body"]),
    ("[[contact.bodies]]\nbody = 'l2'\ncontact = false\nmodulus = 1e5\n", ["contact = false"]),
    ("[[contact.bodies]]\nbody = 'l2'\ncontact = 'no'\n", ["true or false"]),
    ("[[contact.bodies]]\nbody = 'l2'\nshape = 'sphere'\n", ["shape and size"]),
    ("[[contact.bodies]]\nbody = 'l2'\nshape = 'cone'\nsize = [1]\n", ["cone"]),
    ("[contact]\n[[contact.exclude]]\nbodies = ['base']\n", ["two or more"]),
    ("[contact]\n[[contact.exclude]]\nbodies = ['base', 'arm']\n", ["'arm'", "not in the model"]),
    ("[contact]\n[[contact.exclude]]\nbody = ['base', 'l2']\n", ["'body'", "contact.exclude"]),
])
def test_bad_contact_selection_is_a_one_line_error(tmp_path, rest, words):
    with pytest.raises(InputError) as err:
        dynamics_from_spec(read_spec(write_chain(tmp_path, rest)))
    for word in words:
        assert word in str(err.value), str(err.value)


def test_actuator_globs_and_efforts_from_the_file(tmp_path):
    rest = "[[contact.bodies]]\nbody = '*'\ncontact = false\n"
    dynamics = dynamics_from_spec(read_spec(write_chain(tmp_path, rest)))
    # "*": every unactuated revolute joint; j1's <limit effort="7">, j2 states none.
    assert dynamics.describe()["actuator_names"] == ["j1_actuator", "j2_actuator"]
    assert dynamics.u_upper.tolist() == [7.0, np.inf]
    spec = write_chain(tmp_path, rest, actuators='[[model.actuators]]\njoint = "j*"\neffort = 3\n')
    assert dynamics_from_spec(read_spec(spec)).u_upper.tolist() == [3.0, 3.0]


@pytest.mark.parametrize(("actuators", "words"), [
    ('[[model.actuators]]\njoint = "x*"\n', ["'x*'", "matches no", "j1"]),
    ('[[model.actuators]]\njoint = "j1"\n[[model.actuators]]\njoint = "*"\n',
     ["'j1'", "actuated twice"]),
    ('[[model.actuators]]\njoint = "j*"\nname = "m"\n', ["2 joints", "'m'"]),
])
def test_bad_actuator_globs_are_one_line_errors(tmp_path, actuators, words):
    rest = "[[contact.bodies]]\nbody = '*'\ncontact = false\n"
    with pytest.raises(InputError) as err:
        dynamics_from_spec(read_spec(write_chain(tmp_path, rest, actuators=actuators)))
    for word in words:
        assert word in str(err.value), str(err.value)


LOCAL_URDF = """<?xml version="1.0"?>
<robot name="local"><link name="local_link">
  <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>
  </inertial>
  <collision><geometry><mesh filename="package://{uri}/block.obj"/></geometry></collision>
</link>
<joint name="slide" type="prismatic"><parent link="world"/><child link="local_link"/>
  <axis xyz="1 0 0"/><limit effort="5" lower="-1" upper="1" velocity="1"/></joint>
</robot>
"""


def write_local_package(tmp_path, uri, declared):
    folder = tmp_path / "pkg"
    folder.mkdir()
    (folder / "package.xml").write_text(
        f'<?xml version="1.0"?><package format="2"><name>{declared}</name></package>')
    (folder / "robot.urdf").write_text(LOCAL_URDF.format(uri=uri))
    lines = ["v -0.05 -0.05 -0.05", "v 0.05 -0.05 -0.05", "v 0.05 0.05 -0.05",
             "v -0.05 0.05 -0.05", "v -0.05 -0.05 0.05", "v 0.05 -0.05 0.05",
             "v 0.05 0.05 0.05", "v -0.05 0.05 0.05",
             "f 1 3 2", "f 1 4 3", "f 5 6 7", "f 5 7 8", "f 1 2 6", "f 1 6 5",
             "f 2 3 7", "f 2 7 6", "f 3 4 8", "f 3 8 7", "f 4 1 5", "f 4 5 8"]
    (folder / "block.obj").write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("packages", ['{ drake_models = "pkg" }', '["pkg"]'])
def test_a_local_package_named_like_a_drake_builtin_one_wins(tmp_path, packages):
    # drake_models is Drake's own remote package: without the override, package://drake_models
    # would start a download (and fail here).
    write_local_package(tmp_path, "drake_models", "drake_models")
    spec = tmp_path / "local.toml"
    spec.write_text(textwrap.dedent(f"""\
        [model]
        files = ["package://drake_models/robot.urdf"]
        package_paths = {packages}
        [[model.actuators]]
        joint = "slide"
        [contact]
        compliance = "rigid"
        [problem]
        x0 = [0, 0]
        Q = 1
        Qf = 1
        """))
    dynamics = dynamics_from_spec(read_spec(spec))
    assert dynamics.plant.HasBodyNamed("local_link")
    assert dynamics.u_upper.tolist() == [5.0]  # the file's own limit


def test_a_package_xml_of_another_name_is_used_under_the_given_one(tmp_path, caplog):
    write_local_package(tmp_path, "vendor-robots", "vendor_robot_descriptions")
    spec = tmp_path / "local.toml"
    spec.write_text(textwrap.dedent("""\
        [model]
        files = ["package://vendor-robots/robot.urdf"]
        package_paths = { vendor-robots = "pkg" }
        [[model.actuators]]
        joint = "slide"
        [contact]
        compliance = "rigid"
        [problem]
        x0 = [0, 0]
        Q = 1
        Qf = 1
        """))
    with caplog.at_level(logging.INFO, logger="hydroilqr"):
        dynamics = dynamics_from_spec(read_spec(spec))
    assert dynamics.plant.HasBodyNamed("local_link")
    lines = [r for r in caplog.records if "vendor_robot_descriptions" in r.getMessage()]
    assert len(lines) == 1 and "\n" not in lines[0].getMessage()


@pytest.mark.parametrize(("table", "words"), [
    ('{ distribution = "no-such-dist-23" }', ["'no-such-dist-23' is not installed",
                                              "pip install no-such-dist-23"]),
    ('{ distribution = "numpy", path = "no/such/dir" }', ["not a folder", "numpy"]),
    ('{ distribution = "numpy", where = "x" }', ["'where'"]),
    ("3", ["package_paths 'p'"]),
])
def test_bad_distribution_folders_are_one_line_errors(tmp_path, table, words):
    spec = tmp_path / "s.toml"
    spec.write_text(f'[model]\nfiles = ["a.urdf"]\npackage_paths = {{ p = {table} }}\n')
    with pytest.raises(InputError) as err:
        read_spec(spec)
    for word in words:
        assert word in str(err.value), str(err.value)


def test_a_distribution_folder_resolves_to_the_installed_files(tmp_path):
    import numpy

    spec = tmp_path / "s.toml"
    spec.write_text('[model]\nfiles = ["a.urdf"]\n'
                    'package_paths = { np = { distribution = "numpy", path = "numpy" } }\n')
    folder = read_spec(spec)["model"]["package_paths"]["np"]
    assert folder == str(__import__("pathlib").Path(numpy.__file__).parent.resolve())
