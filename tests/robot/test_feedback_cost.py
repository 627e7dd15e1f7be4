"""docs/robot.md's table of what a feedback policy costs on a robot is generated from its stored
measurement (scripts/feedback_cost.py), at a clean commit, and its byte counts are today's code's."""

from __future__ import annotations

import json

import pytest
from repo_scripts import load_script

cost = load_script("feedback_cost")
publish = load_script("publish_run")


def test_the_table_is_the_stored_measurements():
    stored = json.loads(cost.STORED.read_text())
    assert publish.current_block(cost.DOC.read_text(), cost.NAME) == cost.block(stored)
    assert stored["provenance"]["git"]["dirty"] is False and stored["episodes"] >= 20


def test_the_byte_counts_are_what_the_protocol_sends_today():
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnxscript")
    from planboot.robot.feedback import export_policy

    stored = json.loads(cost.STORED.read_text())
    policy, task, env = cost.microwave_policy()
    try:
        got = cost.message_bytes(export_policy(policy, task), task.n_steps, env.n_joints)
    finally:
        env.close()
    assert got == stored["bytes"]
