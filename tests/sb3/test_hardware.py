"""The machine record that every benchmark result carries."""

import json

import torch

from srcp_sb3.common.hardware import machine, machine_line, machines_summary


def test_the_machine_record_names_cpu_capability_threads_and_date():
    m = machine()
    assert m["torch_cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert m["threads"] == torch.get_num_threads() and m["cores"] >= 1
    assert m["cpu"] and m["date"][:4].isdigit()
    assert m["gpu"] is None if not torch.cuda.is_available() else m["gpu"]["name"]
    assert json.loads(json.dumps(m)) == m  # goes into the benchmarks' JSON as it is
    assert m["torch_cpu_capability"] in machine_line(m)


def test_the_summary_has_one_line_per_machine_with_the_load_range():
    a = {**machine(), "load_avg_1m": 1.0}
    b = {**a, "load_avg_1m": 3.5}
    other = {**a, "cpu": "Some Xeon", "torch_cpu_capability": "AVX512"}
    lines = machines_summary([a, b, other, None])
    assert len(lines) == 3
    assert any("1.0–3.5" in line and a["cpu"] in line for line in lines)
    assert any("Some Xeon" in line and "AVX512" in line for line in lines)
    assert "- not recorded" in lines
