"""The hoapstack command line: help everywhere, one-line errors, info numbers from the model."""

from __future__ import annotations

import ast
import json
import subprocess
import sys

import numpy as np
import pytest

from hoapstack.cli import build_parser, main
from hoapstack.geometry import polygon_margin


def hoapstack(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hoapstack.cli", *args], capture_output=True,
                          text=True, timeout=timeout)


def subcommands() -> list[str]:
    parser = build_parser()
    action = next(a for a in parser._actions if a.dest == "command")
    return sorted(action.choices)


def test_info_json_equals_the_model(model, crouched):
    """`hoapstack info --json` parses and its numbers are the model's."""
    out = hoapstack("info", "--json")
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    base = model.standing_base(crouched)
    assert info["joints"] == list(model.joint_names)
    assert info["total_mass_kg"] == pytest.approx(model.total_mass, abs=1e-12)
    np.testing.assert_allclose(info["com_crouched_m"], model.com(crouched, base), atol=1e-12)
    polygon = np.array(info["support_polygon_m"])
    np.testing.assert_allclose(polygon, model.support_polygon(crouched, base), atol=1e-12)
    assert info["com_margin_crouched_m"] == pytest.approx(
        polygon_margin(model.com(crouched, base), polygon))
    assert sum(info["link_masses_kg"].values()) == pytest.approx(model.total_mass)


def test_info_text_shows_joints_and_mass():
    """The human-readable info lists every joint and the total mass."""
    out = hoapstack("info")
    assert out.returncode == 0, out.stderr
    assert "21 joints" in out.stdout and "total mass: 7.160 kg" in out.stdout


def test_help_lists_every_subcommand(capsys):
    """`hoapstack --help` lists each subcommand, and each has its own --help."""
    top = hoapstack("--help")
    assert top.returncode == 0
    names = subcommands()
    assert "info" in names
    for name in names:  # in this process: one interpreter start per subcommand cost 15 s
        assert name in top.stdout
        with pytest.raises(SystemExit) as done:
            main([name, "--help"])
        assert done.value.code == 0, name
        assert "usage:" in capsys.readouterr().out, name


@pytest.mark.parametrize("args", [["bogus"], ["info", "--jsn"]])
def test_bad_usage_is_one_line_and_non_zero(args):
    """Bad usage prints exactly one line on stderr, no traceback, exit code 2."""
    out = hoapstack(*args)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), out.stderr
    assert "Traceback" not in out.stderr


def test_bad_calibration_file_is_one_line(tmp_path):
    """A broken calibration given to info is a one-line error naming the file, exit 1."""
    path = tmp_path / "c.toml"
    path.write_text("format_version = 1\ncounts_per_degree = = 209\n")
    out = hoapstack("info", "--calibration", str(path))
    assert out.returncode == 1
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and "line 2" in lines[0]


def test_urdf_is_generated_from_its_table():
    """The committed URDF is what tools/make_urdf.py writes (no hand edits drift)."""
    from pathlib import Path

    tool = Path(__file__).resolve().parents[1] / "tools" / "make_urdf.py"
    out = subprocess.run([sys.executable, str(tool), "--check"], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout


def test_json_output_is_strict():
    """Figures that could not be measured (NaN, inf) print as null, never as bare NaN."""
    import io
    from contextlib import redirect_stdout

    from hoapstack.commands.common import print_json

    buf = io.StringIO()
    with redirect_stdout(buf):
        print_json({"a": float("nan"), "b": np.array([1.0, np.inf]), "c": np.float32(2.5)})
    assert json.loads(buf.getvalue(), parse_constant=lambda c: pytest.fail(c)) == {
        "a": None, "b": [1.0, None], "c": 2.5}


HEAVY = ("numba", "dartpy", "zenoh", "matplotlib", "ray", "gymnasium", "cma", "scipy",
         "pinocchio", "numpy", "mcap", "cryptography")
"""What only the commands that use them import (together about 2 s before the first output)."""


def _heavy_after(code: str) -> list[str]:
    """The :data:`HEAVY` modules loaded in a fresh interpreter after running ``code``."""
    code += f"\nimport sys; print(sorted(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    return ast.literal_eval(out.stdout.strip().splitlines()[-1])


def test_building_the_parser_and_help_import_no_heavy_library():
    """`hoapstack --help` builds the parser and lists every subcommand without importing
    one: no numba, DART, Zenoh, matplotlib, Ray, gymnasium, pinocchio, not even numpy."""
    code = ("import contextlib, io\n"
            "from hoapstack.cli import build_parser, main\n"
            "build_parser()\n"
            "with contextlib.redirect_stdout(io.StringIO()) as out:\n"
            "    try:\n"
            "        main(['--help'])\n"
            "    except SystemExit as done:\n"
            "        assert done.code == 0, done.code\n"
            "assert 'robustness' in out.getvalue() and 'deploy' in out.getvalue()\n")
    assert _heavy_after(code) == []


def test_info_imports_only_the_model():
    """`hoapstack info` needs the model (pinocchio, numpy), not DART, Zenoh or numba."""
    code = ("import contextlib, io\n"
            "from hoapstack.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    assert main(['info']) == 0\n")
    assert _heavy_after(code) == ["numpy", "pinocchio"]


def test_a_subcommand_parses_its_own_options():
    """The chosen subcommand's module is loaded when parsed: its options and func exist."""
    args = build_parser().parse_args(["sim", "--duration", "0.25", "--backend", "mock"])
    assert args.duration == 0.25 and args.backend == "mock" and callable(args.func)
