"""Task files: the shipped drawer task and load-time validation of bad task files."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest

from planboot.errors import PlanbootError, TaskError
from planboot.tasks.spec import TASK_DIR, TaskSpec, builtin_tasks, load_task

DRAWER_TOML = TASK_DIR / "drawer.toml"
DRAWER_URDF = TASK_DIR / "assets" / "drawer.urdf"
DRAWER_TEXT = DRAWER_TOML.read_text()
# the end of drawer.toml's [search] table: where an edit may start a table of its own
SEARCH_END = "rollouts = 10"


def _edit(text: str, old: str, new: str) -> str:
    """Replace exactly one occurrence (a no-op edit would make a test vacuous)."""
    assert text.count(old) == 1, f"{old!r} occurs {text.count(old)} times in the task text"
    return text.replace(old, new)


def task_text(*edits: tuple[str, str]) -> str:
    """drawer.toml with the object URDF made absolute, then ``edits`` applied."""
    text = _edit(DRAWER_TEXT, 'urdf = "assets/drawer.urdf"', f'urdf = "{DRAWER_URDF.as_posix()}"')
    for old, new in edits:
        text = _edit(text, old, new)
    return text


def write_task(tmp_path: Path, text: str, name: str = "mytask.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def load_error(tmp_path: Path, text: str) -> str:
    path = write_task(tmp_path, text)
    with pytest.raises(TaskError) as err:
        load_task(path)
    return str(err.value)


# ------------------------------------------------------------------ the shipped task


def test_builtin_drawer_is_listed():
    tasks = builtin_tasks()
    assert "drawer" in tasks
    assert tasks["drawer"] == DRAWER_TOML


def test_drawer_loads_with_file_values():
    t = load_task("drawer")
    assert isinstance(t, TaskSpec)
    assert t.name == "drawer"
    assert t.env_id == "planboot/DrawerOpen-v0"
    assert t.policy == "dmp"
    assert t.path == DRAWER_TOML.resolve()
    assert t.horizon == 5.0
    assert t.sim.physics_hz == 240.0 and t.sim.control_hz == 60.0
    assert t.robot.home == (0.0, 0.496, 0.0, -1.083, 0.0, 1.563, 0.0)
    assert t.robot.velocity_limits == (1.71, 1.71, 1.75, 2.27, 2.44, 3.14, 3.14)
    assert t.robot.tool_offset == (0.0, 0.0, 0.045)
    assert t.object.joint == "drawer_slide"
    assert t.object.grasp_link == "handle_grasp"
    assert t.object.start == 0.0 and t.object.goal == 0.30
    assert t.object.base_position == (0.85, 0.0, 0.0)
    assert t.reward.c == 60.0 and t.reward.action_weight == 0.001
    assert t.dmp.n_basis == 32
    assert t.search.iterations == 30 and t.search.rollouts == 10
    # defaults for keys the file leaves out
    assert t.pi2cma.eliteness == 10.0 and t.search.algorithm == ""
    assert t.object.kind == "articulated" and t.fixtures == () and t.robot.tool == ""
    assert t.robot_urdf() == t.resolve("kuka_iiwa/model.urdf")


def test_drawer_timing():
    t = load_task("drawer")
    assert t.substeps == 4  # 240 Hz / 60 Hz
    assert t.control_dt == pytest.approx(1 / 60, abs=1e-15)
    assert t.n_steps == 300  # 5 s at 60 Hz
    assert isinstance(t.n_steps, int) and isinstance(t.substeps, int)


def test_drawer_resolves_relative_asset_next_to_task_file():
    t = load_task("drawer")
    assert t.resolve(t.object.urdf) == DRAWER_URDF.resolve()
    assert t.resolve(t.robot.urdf).name == "model.urdf"
    assert t.resolve(t.robot.urdf).is_file()  # from pybullet_data


def test_load_by_path_equals_load_by_name():
    assert load_task(DRAWER_TOML) == load_task("drawer")
    assert load_task(str(DRAWER_TOML)) == load_task("drawer")


def test_tmp_copy_loads_and_name_defaults_to_file_stem(tmp_path):
    text = task_text(('name = "drawer"\n', ""))
    t = load_task(write_task(tmp_path, text, "my_drawer.toml"))
    assert t.name == "my_drawer"
    assert t.path == (tmp_path / "my_drawer.toml").resolve()
    assert t.object.urdf == DRAWER_URDF.as_posix()


def test_integer_for_float_is_accepted(tmp_path):
    t = load_task(write_task(tmp_path, task_text(("horizon = 5.0", "horizon = 2"))))
    assert t.horizon == 2.0 and isinstance(t.horizon, float)
    assert t.n_steps == 120


def test_to_dict_is_json_serialisable():
    t = load_task("drawer")
    d = json.loads(json.dumps(t.to_dict()))
    assert d["path"] == str(DRAWER_TOML.resolve())
    assert d["name"] == "drawer"
    assert d["horizon"] == 5.0
    assert d["robot"]["home"] == [0.0, 0.496, 0.0, -1.083, 0.0, 1.563, 0.0]
    assert d["object"]["goal"] == 0.30
    assert d["sim"] == {
        "physics_hz": 240.0,
        "control_hz": 60.0,
        "tracking_gain": 10.0,
        "engine": "bullet",
        "bullet": {"joint_erp": 0.2, "solver_residual_threshold": 1e-7},
        "mujoco": {"collision": "mesh", "contact_timeconst": 0.02, "motor_impedance": 0.999},
    }
    assert set(d) == {
        "name",
        "path",
        "description",
        "env_id",
        "policy",
        "horizon",
        "robot",
        "object",
        "fixtures",
        "reward",
        "sim",
        "planning",
        "dmp",
        "search",
        "demos",
        "noise",
        "mlp",
        "npg",
        "suite",
        "safety",
        "pi2cma",
        "variation",
    }
    assert d["search"] == {"iterations": 30, "rollouts": 10, "algorithm": ""}


def test_errors_survive_pickling_across_processes():
    import pickle

    from planboot.errors import ConfigError, PlanningError, RunDirectoryError

    for e in (
        PlanningError("robot_path", "no IK"),
        ConfigError("--seeds", 0, "an integer >= 1"),
        TaskError("horizon: bad"),
        RunDirectoryError("locked"),
    ):
        back = pickle.loads(pickle.dumps(e))
        assert type(back) is type(e) and str(back) == str(e) and vars(back) == vars(e)


# ------------------------------------------------------------------ bad task files

BAD_VALUES = {
    "unknown_top_level": (('policy = "dmp"', 'policy = "dmp"\ncolour = "red"'), ["colour", "unknown key"]),
    "unknown_in_robot": (("[robot]\n", '[robot]\ncolour = "red"\n'), ["robot.colour", "unknown key"]),
    "unknown_in_sim": (("[sim]\n", "[sim]\nphysics = 240.0\n"), ["sim.physics"]),
    "string_horizon": (("horizon = 5.0", 'horizon = "5.0"'), ["horizon", "expected a number"]),
    "bool_horizon": (("horizon = 5.0", "horizon = true"), ["horizon", "expected a number"]),
    "nan_horizon": (("horizon = 5.0", "horizon = nan"), ["horizon", "finite"]),
    "inf_horizon": (("horizon = 5.0", "horizon = inf"), ["horizon", "finite"]),
    "nan_reward": (("c = 60.0", "c = nan"), ["reward.c", "finite"]),
    "inf_in_list": (("home = [0.0, 0.496,", "home = [0.0, -inf,"), ["robot.home[1]", "finite"]),
    "negative_horizon": (("horizon = 5.0", "horizon = -1.0"), ["horizon", "positive"]),
    "zero_horizon": (("horizon = 5.0", "horizon = 0.0"), ["horizon", "positive"]),
    "negative_reward_c": (("c = 60.0", "c = -1.0"), ["reward.c", ">= 0"]),
    "float_for_int": (("n_basis = 32", "n_basis = 32.5"), ["dmp.n_basis", "integer"]),
    "bad_object_kind": (
        ("base_rpy = [0.0, 0.0, 0.0]\njoint", 'base_rpy = [0.0, 0.0, 0.0]\nkind = "floating"\njoint'),
        ["object.kind", "'floating'", "'free'"],
    ),
    "free_object_with_joint": (
        ("base_rpy = [0.0, 0.0, 0.0]\njoint", 'base_rpy = [0.0, 0.0, 0.0]\nkind = "free"\njoint'),
        ["object.joint", "free object"],
    ),
    "missing_fixture": (
        ("[reward]", '[[fixtures]]\nurdf = "no_such_tee.urdf"\n\n[reward]'),
        ["fixtures[0].urdf", "no_such_tee.urdf"],
    ),
    "fixture_not_a_table": (("[reward]", 'fixtures = ["tee.urdf"]\n\n[reward]'), ["fixtures"]),
    "unknown_fixture_key": (
        ("[reward]", '[[fixtures]]\nurdf = "plane.urdf"\nmass = 1.0\n\n[reward]'),
        ["fixtures[0].mass", "unknown key"],
    ),
    "tool_parent_without_tool": (
        ('ee_link = "lbr_iiwa_link_7"', 'ee_link = "lbr_iiwa_link_7"\ntool_parent = "lbr_iiwa_link_7"'),
        ["robot.tool_parent", "robot.tool"],
    ),
    "missing_tool": (
        ('ee_link = "lbr_iiwa_link_7"', 'ee_link = "lbr_iiwa_link_7"\ntool = "no_bat.urdf"'),
        ["robot.tool", "no_bat.urdf"],
    ),
    "short_base_position": (
        ("base_position = [0.85, 0.0, 0.0]", "base_position = [0.85, 0.0]"),
        ["object.base_position", "3 numbers"],
    ),
    "path_key": (('policy = "dmp"', 'policy = "dmp"\npath = "/tmp/x.toml"'), ["path"]),
    "bad_policy": (('policy = "dmp"', 'policy = "rnn"'), ["policy", "'rnn'"]),
    "goal_outside_limits": (("goal = 0.30", "goal = 0.5"), ["object.goal", "0.5", "0.3"]),
    "start_outside_limits": (("start = 0.0", "start = -0.1"), ["object.start"]),
    "start_equals_goal": (("goal = 0.30", "goal = 0.0"), ["object.goal", "object.start"]),
    "missing_joint": (('joint = "drawer_slide"', 'joint = "no_such_joint"'), ["object.joint", "no_such_joint"]),
    "fixed_task_joint": (
        ('joint = "drawer_slide"', 'joint = "handle_mount"'),
        ["object.joint", "handle_mount", "fixed"],
    ),
    "missing_grasp_link": (
        ('grasp_link = "handle_grasp"', 'grasp_link = "no_such_link"'),
        ["object.grasp_link", "no_such_link"],
    ),
    "grasp_link_not_moved": (
        ('grasp_link = "handle_grasp"', 'grasp_link = "cabinet"'),
        ["object.grasp_link", "cabinet", "drawer_slide"],
    ),
    "missing_ee_link": (('ee_link = "lbr_iiwa_link_7"', 'ee_link = "no_such_link"'), ["robot.ee_link", "no_such_link"]),
    "short_ee_chain": (('ee_link = "lbr_iiwa_link_7"', 'ee_link = "lbr_iiwa_link_3"'), ["robot.ee_link", "3 movable"]),
    "home_too_short": (
        ("home = [0.0, 0.496, 0.0, -1.083, 0.0, 1.563, 0.0]", "home = [0.0, 0.496, 0.0, -1.083, 0.0, 1.563]"),
        ["robot.home", "6 values", "expected 7"],
    ),
    "home_outside_limits": (("home = [0.0, 0.496,", "home = [0.0, 3.0,"), ["robot.home", "lbr_iiwa_joint_2", "3.0"]),
    "velocity_limits_too_long": (
        ("velocity_limits = [1.71,", "velocity_limits = [1.0, 1.71,"),
        ["robot.velocity_limits", "8 values"],
    ),
    "zero_velocity_limit": (
        ("velocity_limits = [1.71,", "velocity_limits = [0.0,"),
        ["robot.velocity_limits", "positive"],
    ),
    "control_hz_not_dividing": (("control_hz = 60.0", "control_hz = 70.0"), ["sim.control_hz", "70.0"]),
    "control_hz_above_physics": (("control_hz = 60.0", "control_hz = 480.0"), ["sim.control_hz"]),
    "zero_joint_erp": (
        (SEARCH_END, SEARCH_END + "\n[sim.bullet]\njoint_erp = 0.0"),
        ["sim.bullet.joint_erp", "0.0", "(0, 1]"],
    ),
    "negative_solver_residual": (
        (SEARCH_END, SEARCH_END + "\n[sim.bullet]\nsolver_residual_threshold = -1e-7"),
        ["sim.bullet.solver_residual_threshold", "-1e-07", "[0, 1)"],
    ),
    "bad_engine": (('engine = "bullet"', 'engine = "ode"'), ["sim.engine", "'ode'", "'bullet'", "'mujoco'"]),
    "unknown_in_sim_bullet": (
        (SEARCH_END, SEARCH_END + "\n[sim.bullet]\nerp = 0.1"),
        ["sim.bullet.erp", "unknown key", "joint_erp"],
    ),
    "bad_mujoco_collision": (
        (SEARCH_END, SEARCH_END + '\n[sim.mujoco]\ncollision = "voxel"'),
        ["sim.mujoco.collision", "'mesh'", "'primitive'"],
    ),
    "short_contact_timeconst": (
        (SEARCH_END, SEARCH_END + "\n[sim.mujoco]\ncontact_timeconst = 0.001"),
        ["sim.mujoco.contact_timeconst", "0.001", "two physics steps"],
    ),
    "zero_contact_timeconst": (
        (SEARCH_END, SEARCH_END + "\n[sim.mujoco]\ncontact_timeconst = 0.0"),
        ["sim.mujoco.contact_timeconst", "positive"],
    ),
    "motor_impedance_one": (
        (SEARCH_END, SEARCH_END + "\n[sim.mujoco]\nmotor_impedance = 1.0"),
        ["sim.mujoco.motor_impedance", "1.0", "[0.0001, 0.9999]"],
    ),
    "negative_motor_impedance": (
        (SEARCH_END, SEARCH_END + "\n[sim.mujoco]\nmotor_impedance = -0.5"),
        ["sim.mujoco.motor_impedance", "-0.5", "[0.0001, 0.9999]"],
    ),
    "unknown_in_sim_mujoco": (
        (SEARCH_END, SEARCH_END + '\n[sim.mujoco]\nintegrator = "RK4"'),
        ["sim.mujoco.integrator", "unknown key"],
    ),
    "erp_in_both_places": (
        ('engine = "bullet"', 'engine = "bullet"\njoint_erp = 0.1\n[sim.bullet]\njoint_erp = 0.1'),
        ["sim.joint_erp", "sim.bullet.joint_erp"],
    ),
    "bad_bc_loss": ((SEARCH_END, SEARCH_END + '\n[mlp]\nbc_loss = "l1"'), ["mlp.bc_loss", "'l1'", "'mle'"]),
    "empty_hidden": ((SEARCH_END, SEARCH_END + "\n[mlp]\nhidden = []"), ["mlp.hidden"]),
    "zero_bc_epochs": ((SEARCH_END, SEARCH_END + "\n[mlp]\nbc_epochs = 0"), ["mlp.bc_epochs"]),
    "bad_weighting": (
        (SEARCH_END, SEARCH_END + '\n[npg]\ndapg_weighting = "max"'),
        ["npg.dapg_weighting", "'max'", "'paper'"],
    ),
    "gamma_above_one": ((SEARCH_END, SEARCH_END + "\n[npg]\ngamma = 1.5"), ["npg.gamma", "1.5", "<= 1"]),
    "gae_lambda_above_one": ((SEARCH_END, SEARCH_END + "\n[npg]\ngae_lambda = 2.0"), ["npg.gae_lambda", "2.0"]),
    "negative_step_size": ((SEARCH_END, SEARCH_END + "\n[npg]\nstep_size = -0.1"), ["npg.step_size"]),
    "unknown_in_npg": ((SEARCH_END, SEARCH_END + "\n[npg]\ndelta = 0.1"), ["npg.delta", "unknown key"]),
    "bad_demo_count": ((SEARCH_END, SEARCH_END + "\n[demos]\nn = 0"), ["demos.n"]),
    "absurd_demo_count": ((SEARCH_END, SEARCH_END + "\n[demos]\nn = 100000"), ["demos.n", "at most 1000"]),
    "absurd_rollouts": (("rollouts = 10", "rollouts = 1000000"), ["search.rollouts", "at most 10000"]),
    "bad_dmp_fit": (('fit = "lwr"', 'fit = "gmr"'), ["dmp.fit", "'gmr'", "'lwr'", "'ridge'"]),
    "bad_planner": (
        ("ik_restarts = 10", 'ik_restarts = 10\nplanner = "prm"'),
        ["planning.planner", "'prm'", "'rrtconnect'", "'rrtstar'"],
    ),
    "zero_rrtstar_iterations": (
        ("ik_restarts = 10", "ik_restarts = 10\nrrtstar_iterations = 0"),
        ["planning.rrtstar_iterations", "positive"],
    ),
    "negative_ceiling": (("[pi2cma]", "[pi2cma]\ncovariance_ceiling = -1.0"), ["pi2cma.covariance_ceiling", ">= 0"]),
    "ceiling_below_floor": (
        ("[pi2cma]", "[pi2cma]\ncovariance_ceiling = 0.01"),
        ["pi2cma.covariance_ceiling", "0.01", "covariance_floor (0.05)"],
    ),
    "inf_ceiling": (("[pi2cma]", "[pi2cma]\ncovariance_ceiling = inf"), ["pi2cma.covariance_ceiling", "finite"]),
    "negative_random_exploration": (
        ("random_weight_std = 0.2 ", "random_weight_std = -0.1 "),
        ["pi2cma.random_weight_std", ">= 0"],
    ),
    "shared_not_bool": ((SEARCH_END, SEARCH_END + "\n[demos]\nshared = 1"), ["demos.shared", "true or false"]),
    "effort_limits_too_short": (("effort_limits = [176.0,", "effort_limits = ["), ["robot.effort_limits", "6 values"]),
    "zero_effort_limit": (("effort_limits = [176.0,", "effort_limits = [0.0,"), ["robot.effort_limits", "positive"]),
    "missing_robot_urdf": (
        ('urdf = "kuka_iiwa/model.urdf"', 'urdf = "kuka_iiwa/no_such_model.urdf"'),
        ["robot.urdf", "no_such_model.urdf", "not found"],
    ),
    "bad_grasp_roll": (
        ('grasp_roll = "fixed"', 'grasp_roll = "loose"'),
        ["object.grasp_roll", "'loose'", "'free'", "'fixed'"],
    ),
    "grasp_roll_not_a_string": (('grasp_roll = "fixed"', "grasp_roll = true"), ["object.grasp_roll", "a string"]),
    "bad_approach_word": (
        ('grasp_roll = "fixed"', 'approach = "sideways"'),
        ["object.approach", "'sideways'", '"auto"'],
    ),
    "zero_approach": (
        ('grasp_roll = "fixed"', "approach = [0.0, 0.0, 0.0]"),
        ["object.approach", "[0.0, 0.0, 0.0]", "non-zero"],
    ),
    "short_approach": (
        ('grasp_roll = "fixed"', "approach = [1.0, 0.0]"),
        ["object.approach", "[1.0, 0.0]", "[x, y, z]"],
    ),
    "approach_a_number": (('grasp_roll = "fixed"', "approach = 3"), ["object.approach", "3", "a string or a list"]),
    "nan_approach": (('grasp_roll = "fixed"', "approach = [nan, 0.0, 1.0]"), ["object.approach[0]", "finite"]),
    "approach_of_strings": (('grasp_roll = "fixed"', 'approach = ["x", "y", "z"]'), ["object.approach[0]", "a number"]),
}


@pytest.mark.parametrize("case", sorted(BAD_VALUES))
def test_bad_value_raises_task_error_naming_key(tmp_path, case):
    edit, expected = BAD_VALUES[case]
    msg = load_error(tmp_path, task_text(edit))
    for part in expected:
        assert part in msg, f"{part!r} not in {msg!r}"


def test_missing_object_urdf(tmp_path):
    missing = tmp_path / "nope" / "drawer.urdf"
    text = task_text((f'urdf = "{DRAWER_URDF.as_posix()}"', f'urdf = "{missing.as_posix()}"'))
    msg = load_error(tmp_path, text)
    assert "object.urdf" in msg and "not found" in msg and str(missing) in msg


def test_missing_relative_object_urdf(tmp_path):
    # the shipped text, copied elsewhere: "assets/drawer.urdf" does not exist next to the copy
    msg = load_error(tmp_path, DRAWER_TEXT)
    assert "object.urdf" in msg and "assets/drawer.urdf" in msg


def test_malformed_toml(tmp_path):
    path = write_task(tmp_path, task_text(("horizon = 5.0", "horizon = = 5.0")))
    with pytest.raises(TaskError) as err:
        load_task(path)
    assert "malformed TOML" in str(err.value)
    assert str(path) in str(err.value)


def test_non_utf8_toml(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(b'description = "caf\xe9"\n')
    with pytest.raises(TaskError, match="malformed TOML"):
        load_task(path)


def _broken_urdf(tmp_path: Path) -> Path:
    broken = tmp_path / "broken.urdf"
    broken.write_text(DRAWER_URDF.read_text()[:2500] + '\n  <link name="x">\n</robot>\n')
    return broken


def test_malformed_urdf_xml(tmp_path):
    broken = _broken_urdf(tmp_path)
    text = task_text((f'urdf = "{DRAWER_URDF.as_posix()}"', f'urdf = "{broken.as_posix()}"'))
    msg = load_error(tmp_path, text)
    assert "malformed XML" in msg
    assert str(broken) in msg


def test_malformed_urdf_message_names_key(tmp_path):
    broken = _broken_urdf(tmp_path)
    text = task_text((f'urdf = "{DRAWER_URDF.as_posix()}"', f'urdf = "{broken.as_posix()}"'))
    msg = load_error(tmp_path, text)
    assert msg.startswith("object.urdf: ")
    assert "malformed XML" in msg


def test_malformed_robot_urdf_message_names_key(tmp_path):
    broken = _broken_urdf(tmp_path)
    text = task_text(('urdf = "kuka_iiwa/model.urdf"', f'urdf = "{broken.as_posix()}"'))
    msg = load_error(tmp_path, text)
    assert msg.startswith("robot.urdf: ")
    assert str(broken) in msg


def test_urdf_with_wrong_root_element(tmp_path):
    bad = tmp_path / "notrobot.urdf"
    bad.write_text('<?xml version="1.0"?>\n<sdf><link name="a"/></sdf>\n')
    text = task_text((f'urdf = "{DRAWER_URDF.as_posix()}"', f'urdf = "{bad.as_posix()}"'))
    msg = load_error(tmp_path, text)
    assert "<sdf>" in msg and "<robot>" in msg


@pytest.mark.parametrize("name", ["drawer.yaml", "drawer", "no_such_builtin", "task.toml.bak"])
def test_not_a_toml_path(tmp_path, name):
    path = tmp_path / name
    path.write_text(task_text())
    with pytest.raises(TaskError) as err:
        load_task(path)
    msg = str(err.value)
    assert msg.startswith("task: ")
    assert ".toml" in msg and "drawer" in msg  # lists the built-in tasks


def test_missing_toml_file(tmp_path):
    path = tmp_path / "absent.toml"
    with pytest.raises(TaskError) as err:
        load_task(path)
    assert str(err.value).startswith("task: ")
    assert "does not exist" in str(err.value) and str(path) in str(err.value)


def test_task_is_frozen():
    t = load_task("drawer")
    with pytest.raises(AttributeError):
        t.horizon = 1.0  # type: ignore[misc]
    assert math.isclose(t.horizon, 5.0)


def test_optional_robot_keys_default_from_the_urdf(tmp_path):
    text = task_text(
        ("home = [0.0, 0.496, 0.0, -1.083, 0.0, 1.563, 0.0]   # flange 0.6 m up, pointing down, 0.6 m out\n", ""),
        ("velocity_limits = [1.71, 1.71, 1.75, 2.27, 2.44, 3.14, 3.14]\n", ""),
        ("acceleration_limits = [5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0]\n", ""),
    )
    t = load_task(write_task(tmp_path, text))
    assert t.robot.home == (0.0,) * 7  # zero is inside every KUKA joint's limits
    assert t.robot.velocity_limits == (10.0,) * 7  # the URDF's <limit velocity="10">
    assert t.robot.acceleration_limits == (5.0,) * 7


def test_effort_limits_default_to_the_urdfs_and_the_builtin_tasks_set_the_datasheets():
    iiwa = (176.0, 176.0, 110.0, 110.0, 110.0, 40.0, 40.0)  # KUKA LBR iiwa 7 R800, N·m
    for name in ("drawer", "microwave", "microwave-near", "tball"):
        assert load_task(name).robot.effort_limits == iiwa, name


def test_effort_limits_default_from_the_urdf(tmp_path):
    text = task_text(("effort_limits = [176.0, 176.0, 110.0, 110.0, 110.0, 40.0, 40.0]\n", ""))
    assert "effort_limits" not in text
    t = load_task(write_task(tmp_path, text))
    assert t.robot.effort_limits == (300.0,) * 7  # pybullet_data's KUKA: <limit effort="300">


def test_new_keys_default_to_the_papers_choices():
    t = load_task("drawer")
    assert t.dmp.fit == "lwr" and t.planning.planner == "rrtconnect" and not t.demos.shared
    assert t.pi2cma.covariance_ceiling == 0.0  # none: the exploration may grow


def test_velocity_limits_required_when_the_urdf_has_none(tmp_path):
    src = Path(load_task("drawer").resolve("kuka_iiwa/model.urdf"))
    robot = tmp_path / "kuka_noveloc.urdf"
    robot.write_text(
        re.sub(r' velocity="[0-9.]+"', "", src.read_text()).replace(
            'filename="meshes/', f'filename="{src.parent.as_posix()}/meshes/'
        )
    )
    text = task_text(
        ('urdf = "kuka_iiwa/model.urdf"', f'urdf = "{robot.as_posix()}"'),
        ("velocity_limits = [1.71, 1.71, 1.75, 2.27, 2.44, 3.14, 3.14]\n", ""),
    )
    msg = load_error(tmp_path, text)
    assert "robot.velocity_limits" in msg and "lbr_iiwa_joint_1" in msg and "expected 7 values" in msg


def test_approach_and_grasp_roll_load_with_their_defaults(tmp_path):
    t = load_task(write_task(tmp_path, task_text(('grasp_roll = "fixed"', 'approach = "auto"'))))
    assert t.object.approach == "auto" and t.object.grasp_roll == "free"  # "free" is the default
    t = load_task(write_task(tmp_path, task_text(('grasp_roll = "fixed"', "approach = [1, 0, -1]")), "vec.toml"))
    assert t.object.approach == (1.0, 0.0, -1.0) and t.object.grasp_roll == "free"
    assert load_task("drawer").object.approach == () and load_task("drawer").object.grasp_roll == "fixed"
    # through a run directory's config.json and back
    from planboot.tasks.spec import task_from_dict

    assert task_from_dict(json.loads(json.dumps(t.to_dict()))).object.approach == (1.0, 0.0, -1.0)


def test_a_free_object_takes_no_approach(tmp_path):
    tball = (TASK_DIR / "tball.toml").read_text()
    for asset in ("paddle", "ball", "tee"):
        tball = _edit(tball, f'"assets/{asset}.urdf"', f'"{(TASK_DIR / "assets" / f"{asset}.urdf").as_posix()}"')
    msg = load_error(tmp_path, _edit(tball, 'grasp_roll = "fixed"', 'approach = "auto"'))
    assert "object.approach" in msg and "object.axis" in msg


# ------------------------------------------------------------------ overrides (--set)


def test_overrides_are_read_as_toml_values_or_bare_words():
    t = load_task(
        "drawer",
        [
            "search.rollouts=3",
            "npg.dapg_lambda0=0.1",
            "demos.shared=true",
            "mlp.hidden=[64, 48]",
            "policy=mlp",
            "sim.engine=mujoco",
            "sim.mujoco.collision=primitive",
            'description="a  quoted one"',
            "robot.home=[0,0,0,0,0,0,0]",
        ],
    )
    assert t.search.rollouts == 3 and isinstance(t.search.rollouts, int)
    assert t.npg.dapg_lambda0 == 0.1  # a table drawer.toml does not have: created
    assert t.demos.shared is True
    assert t.mlp.hidden == (64, 48)
    assert t.policy == "mlp" and t.sim.engine == "mujoco" and t.sim.mujoco.collision == "primitive"
    assert t.description == "a  quoted one"
    assert t.robot.home == (0.0,) * 7
    base = load_task("drawer")  # the rest is the file's, and the file's own load is untouched
    assert t.search.iterations == base.search.iterations == 30 and t.robot.urdf == base.robot.urdf
    assert base.search.rollouts == 10 and base.policy == "dmp" and base.sim.mujoco.collision == "mesh"


def test_overrides_in_order_and_as_a_mapping():
    assert load_task("drawer", ["search.rollouts=3", "search.rollouts=7"]).search.rollouts == 7
    t = load_task(
        "drawer",
        {
            "search.rollouts": 4,
            "pi2cma.goal_std": "0.25",
            "demos.shared": True,
            "mlp.hidden": [8],
            "planning.planner": "rrtstar",
        },
    )
    assert (t.search.rollouts, t.pi2cma.goal_std, t.demos.shared, t.mlp.hidden, t.planning.planner) == (
        4,
        0.25,
        True,
        (8,),
        "rrtstar",
    )
    from planboot.tasks.spec import apply_overrides

    data = {"search": {"rollouts": 10}}
    assert apply_overrides(data, ["search.rollouts=2", "sim.mujoco.collision=primitive"]) == {
        "search": {"rollouts": 2},
        "sim": {"mujoco": {"collision": "primitive"}},
    }
    assert data == {"search": {"rollouts": 10}}  # not changed in place


@pytest.mark.parametrize(
    "edit, override",
    [
        (("rollouts = 10", "rollouts = 0"), "search.rollouts=0"),
        (("rollouts = 10", "rollouts = 2.5"), "search.rollouts=2.5"),
        (("rollouts = 10", 'rollouts = "3"'), 'search.rollouts="3"'),
        (("rollouts = 10", "rollouts = 10\nrolouts = 3"), "search.rolouts=3"),
        (("rollouts = 10", "rollouts = 10\n[serch]\nrollouts = 3"), "serch.rollouts=3"),
        (('engine = "bullet"', 'engine = "ode"'), "sim.engine=ode"),
        (("rollouts = 10", "rollouts = 10\n[mlp]\nhidden = [0]"), "mlp.hidden=[0]"),
        (("rollouts = 10", "rollouts = 10\n[mlp]\nhidden = [4, 4.5]"), "mlp.hidden=[4,4.5]"),
        (("rollouts = 10", 'rollouts = 10\n[sim.mujoco]\ncollision = "boxes"'), "sim.mujoco.collision=boxes"),
    ],
)
def test_a_bad_override_gives_the_task_files_message_and_where_it_came_from(tmp_path, edit, override):
    in_file = load_error(tmp_path, task_text(edit))
    with pytest.raises(TaskError) as err:
        load_task(write_task(tmp_path, task_text(), "plain.toml"), [override])
    assert str(err.value) == f"{in_file} (from --set {override})"


def test_an_override_breaking_a_cross_field_check_is_named():
    with pytest.raises(TaskError) as err:
        load_task("drawer", ["search.rollouts=3", "sim.physics_hz=100"])
    assert str(err.value) == (
        "sim.control_hz: got 60.0; expected physics_hz / control_hz to be a whole number "
        ">= 1 (with --set search.rollouts=3, sim.physics_hz=100)"
    )
    # the task file's own error stays the file's: an unrelated override is not blamed for it
    with pytest.raises(TaskError) as err:
        load_task("drawer", ["search.rollouts=3", "search.rollouts=0", "search.rollouts=5", "horizon=-1"])
    assert str(err.value) == "horizon: got -1.0; expected a positive number (from --set horizon=-1)"


def test_a_task_files_own_error_is_not_blamed_on_an_override(tmp_path):
    path = write_task(tmp_path, task_text(("rollouts = 10", 'rollouts = 10\n[sim.mujoco]\ncollision = "boxes"')))
    with pytest.raises(TaskError) as err:
        load_task(path, ["search.rollouts=3"])
    assert str(err.value) == load_error(
        tmp_path, task_text(("rollouts = 10", 'rollouts = 10\n[sim.mujoco]\ncollision = "boxes"'))
    )


@pytest.mark.parametrize(
    "override, message",
    [
        (
            "search.rollouts",
            "--set: got 'search.rollouts'; expected SECTION.KEY=VALUE, e.g. search.rollouts=3 or "
            "sim.mujoco.collision=primitive",
        ),
        ("=3", "--set: got '=3'; expected SECTION.KEY=VALUE"),
        ("search..rollouts=3", "--set: got 'search..rollouts=3'; expected SECTION.KEY=VALUE"),
        ("search.=3", "--set: got 'search.=3'; expected SECTION.KEY=VALUE"),
        (
            "search={rollouts = 3}",
            "--set: got 'search={rollouts = 3}'; expected a value, not a table (set its keys one "
            "at a time, search.KEY=VALUE)",
        ),
        (
            "fixtures.urdf=table.urdf",
            "--set: got 'fixtures.urdf=table.urdf'; fixtures is an array of tables "
            "([[fixtures]]), which --set cannot change (edit the task file)",
        ),
        ("fixtures=[]", "--set: got 'fixtures=[]'; fixtures is an array of tables"),
        (
            "horizon.seconds=3",
            "--set: got 'horizon.seconds=3'; horizon is a value, not a table (expected horizon=VALUE)",
        ),
        ("sim.engine.name=bullet", "--set: got 'sim.engine.name=bullet'; sim.engine is a value, not a table"),
        ("path=/tmp/x.toml", "path: unknown key; the task's path is where its file is (from --set path=/tmp/x.toml)"),
        # the value is one TOML value or else text: a newline cannot smuggle in another key
        ("search.rollouts=3\nhorizon = 1", "search.rollouts: got '3\\nhorizon = 1'; expected an integer"),
    ],
)
def test_malformed_overrides(override, message):
    with pytest.raises(TaskError) as err:
        load_task("drawer", [override])
    assert str(err.value).startswith(message), str(err.value)
    assert "\n" not in str(err.value)


def test_overrides_of_a_stored_task():
    from planboot.tasks.spec import task_from_dict

    d = json.loads(json.dumps(load_task("drawer").to_dict()))
    t = task_from_dict(d, ["horizon=8", "sim.mujoco.contact_timeconst=0.05"])
    assert t.horizon == 8.0 and t.sim.mujoco.contact_timeconst == 0.05 and t.name == "drawer"
    assert d["horizon"] == 5.0  # the stored dict is left as it was
    with pytest.raises(TaskError, match=r"^reward\.c: got -1\.0; expected a number >= 0 \(from --set reward\.c=-1\)$"):
        task_from_dict(d, ["reward.c=-1"])


def test_pi2cma_keys_moved_out_of_search_are_read_with_a_warning(tmp_path, caplog):
    """Version 0.2 split [search] into the budgets and [pi2cma]: an old task file still loads (the
    key read where it lives now, with a warning); both spellings at once is an error."""
    old = _edit(DRAWER_TEXT, "rollouts = 10\n", "rollouts = 10\neliteness = 7.0\n")
    path = tmp_path / "drawer.toml"
    path.write_text(old.replace("assets/", str(DRAWER_URDF.parent) + "/"))
    with caplog.at_level("WARNING", logger="planboot"):
        t = load_task(path)
    assert t.pi2cma.eliteness == 7.0 and t.pi2cma.random_weight_std == 0.2
    assert "search.eliteness is deprecated" in caplog.text and "[pi2cma] eliteness" in caplog.text
    both = _edit(old, "[pi2cma]\n", "[pi2cma]\neliteness = 8.0\n")
    path.write_text(both.replace("assets/", str(DRAWER_URDF.parent) + "/"))
    with pytest.raises(TaskError, match=r"search\.eliteness: given with pi2cma\.eliteness"):
        load_task(path)


def test_an_old_run_directory_task_dict_upgrades_to_todays(tmp_path):
    """A config.json written before the split (the PI²-CMA keys in "search", no "pi2cma", no
    "algorithm") upgrades to exactly what to_dict() gives today, so the run still resumes."""
    from planboot.tasks.spec import upgrade_task_dict

    now = load_task("drawer").to_dict()
    old = {k: v for k, v in now.items() if k != "pi2cma"}
    old["search"] = {"iterations": 30, "rollouts": 10, **now["pi2cma"]}
    assert upgrade_task_dict(old)["search"] == now["search"]
    assert upgrade_task_dict(old) == now
    assert upgrade_task_dict(now) == now
    # before [sim.bullet] solver_residual_threshold: PyBullet's own 1e-7, which those runs used
    older = {**now, "sim": {**now["sim"], "bullet": {"joint_erp": 0.2}}}
    assert upgrade_task_dict(older) == now and now["sim"]["bullet"]["solver_residual_threshold"] == 1e-7
    exact = load_task("drawer", ["sim.bullet.solver_residual_threshold=0"]).to_dict()
    assert upgrade_task_dict(exact) == exact and exact["sim"]["bullet"]["solver_residual_threshold"] == 0
    # before [object] grasp_point (issue 33): every run aimed at the grasp link's origin, which the
    # built-in tasks still say; a free object's contact point was on its surface
    for name, want in (("drawer", "origin"), ("microwave", "origin"), ("tball", "surface")):
        task = load_task(name).to_dict()
        assert task["object"]["grasp_point"] == want
        before = {**task, "object": {k: v for k, v in task["object"].items() if k != "grasp_point"}}
        assert upgrade_task_dict(before) == task


# ------------------------------------------------------------------ each table's owner


def test_fields_declare_only_known_checks_and_the_choices_are_their_owners():
    """A field's metadata holds only the checks the loader applies (a misspelt one would check
    nothing), and every choice list is the constant its owner reads: the planner's, the DMP's, the
    cloning's, DAPG's and the MuJoCo engine's names are each written once."""
    from planboot import benchmarks
    from planboot.planning import ompl_planner
    from planboot.planning import settings as planning
    from planboot.policies import dmp, mlp
    from planboot.policies import settings as policies
    from planboot.search import dapg
    from planboot.search import settings as search
    from planboot.sim import settings as sim
    from planboot.tasks import spec

    used = {check for _, f, _ in spec.task_fields() for check in f.metadata}
    assert used == set(spec.FIELD_CHECKS)
    chosen = spec.choices()
    assert chosen["planning.planner"] == planning.PLANNERS and ompl_planner.PLANNERS is planning.PLANNERS
    assert chosen["dmp.fit"] == policies.FIT_METHODS and dmp.FIT_METHODS is policies.FIT_METHODS
    assert chosen["mlp.bc_loss"] == policies.BC_LOSSES and mlp.BC_LOSSES is policies.BC_LOSSES
    assert chosen["npg.dapg_weighting"] == search.WEIGHTINGS and dapg.WEIGHTINGS is search.WEIGHTINGS
    assert chosen["sim.mujoco.collision"] == tuple(sim.COLLISIONS) and benchmarks.COLLISIONS is sim.COLLISIONS
    # the owners refuse what the task file refuses, in their own words
    with pytest.raises(PlanbootError, match=r"fit_method: got 'gmr'; expected one of \('lwr', 'ridge'\)"):
        dmp.DMPConfig(fit_method="gmr")
    with pytest.raises(PlanbootError, match=r"weighting: got 'max'; expected 'paper' or 'mjrl'"):
        dapg.DAPGConfig(weighting="max")


def test_a_table_checks_itself_with_its_prefix():
    """The settings dataclasses' own checks name the dotted key they are given (the spec assembles
    them under their tables)."""
    from planboot.robot.settings import SafetySpec
    from planboot.search.settings import PI2CMASpec
    from planboot.sim.settings import MujocoSimSpec, SimSpec

    with pytest.raises(
        TaskError,
        match=r"^safety\.workspace_max: got \[1\.0, 1\.0, 0\.0\]; expected each coordinate "
        r"above workspace_min's \(\[0\.0, 0\.0, 0\.0\]; z is not\)$",
    ):
        SafetySpec(workspace_min=(0.0, 0.0, 0.0), workspace_max=(1.0, 1.0, 0.0)).check("safety")
    with pytest.raises(
        TaskError,
        match=r"^pi2cma\.covariance_ceiling: got 0\.01; expected 0 \(none\) or a value >= "
        r"pi2cma\.covariance_floor \(0\.05\)$",
    ):
        PI2CMASpec(covariance_ceiling=0.01).check("pi2cma")
    SimSpec(physics_hz=100.0, control_hz=50.0).check("sim")  # the default 0.02 s: two steps at 100 Hz
    with pytest.raises(
        TaskError,
        match=r"^sim\.mujoco\.contact_timeconst: got 0\.01; expected at least two physics "
        r"steps \(0\.02 s\)",
    ):
        SimSpec(physics_hz=100.0, control_hz=50.0, mujoco=MujocoSimSpec(contact_timeconst=0.01)).check("sim")
    with pytest.raises(TaskError, match=r"^sim\.control_hz: got 30\.0; expected physics_hz / control_hz to be a whole"):
        SimSpec(physics_hz=100.0, control_hz=30.0).check("sim")


def test_a_plugins_table_declares_its_checks_as_the_task_files_do():
    import dataclasses

    from planboot import registry
    from planboot.tasks.spec import task_from_mapping

    @dataclasses.dataclass(frozen=True)
    class Settings:
        population: int = dataclasses.field(default=8, metadata={"positive": True, "at_most": 64})
        mode: str = dataclasses.field(default="a", metadata={"one_of": ("a", "b")})

    registry.register_search("checked-search", lambda *a: None, settings=Settings)
    try:
        base = load_task("drawer").to_dict()
        loaded = task_from_mapping({**base, "checked-search": {"population": 64}})
        assert loaded.table("checked-search").population == 64
        for table, message in (
            ({"population": 0}, "checked-search.population: got 0; expected a positive number"),
            ({"population": 65}, "checked-search.population: got 65; expected at most 64"),
            ({"mode": "c"}, "checked-search.mode: got 'c'; expected one of 'a', 'b'"),
        ):
            with pytest.raises(TaskError) as err:
                task_from_mapping({**base, "checked-search": table})
            assert str(err.value) == message
    finally:
        registry.unregister("checked-search")
