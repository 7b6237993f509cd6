"""normaltools/choices.py is the one place every option's names live: the command line reads its
choices from there, the library validates against the same mappings, and it stays light."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from normaltools import choices

CLI = Path(__file__).resolve().parent.parent / "cli"

#: Literal choice tuples still in cli/, each with the reason it stays (none of them this module's).
KNOWN_LITERALS = {
    ("texture_output.py", "--dds-header"): "the texture writer's file (issue 19, item 1): to read choices.DDS_HEADERS",
}


def _literal_choices():
    """(file, option) of every add_argument(..., choices=<a literal tuple or list>) in cli/."""
    found = set()
    for path in sorted(CLI.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not (isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "add_argument"):
                continue
            for keyword in node.keywords:
                if keyword.arg == "choices" and isinstance(keyword.value, (ast.Tuple, ast.List)):
                    option = next((arg.value for arg in node.args if isinstance(arg, ast.Constant)), "?")
                    found.add((path.name, option))
    return found


def test_no_literal_choice_tuple_is_left_in_the_cli():
    assert _literal_choices() == set(KNOWN_LITERALS)


def test_choices_imports_no_numpy():
    code = "import sys, normaltools.choices; sys.exit('numpy' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_the_library_validates_against_the_same_names():
    from normaltools import bake, cubemap, curvature, shading
    from normaltools.io import cubemap as cubemap_files
    from normaltools.render import scenes

    assert bake.BAKE_TANGENTS is choices.BAKE_TANGENTS and bake.BAKE_SPACES is choices.BAKE_SPACES
    assert cubemap.STORAGES is choices.CUBEMAP_STORAGES and cubemap.FILTERS is choices.CUBEMAP_FILTERS
    assert cubemap.CHOICE_STORAGES is choices.CUBEMAP_CHOICE_STORAGES
    assert cubemap_files.LAYOUTS is choices.CUBEMAP_LAYOUTS
    assert curvature.CURVATURE_BORDERS is choices.CURVATURE_BORDERS
    assert shading.LIGHTING is choices.LIGHTING_SPACES and shading.NORMALIZE is choices.NORMALIZATIONS
    assert set(scenes.SCENES) == {*choices.SCENES, "MESH FILE"}
    assert set(choices.BAKE_TANGENTS) < set(choices.TANGENT_FRAMES)
    assert set(choices.HEIGHT_BITS) < set(choices.BITS) and set(choices.CURVATURE_BITS) < set(choices.BITS)
    assert set(choices.PREVIEW_READINGS) == {"both", *choices.Y_CONVENTIONS}


def test_names_the_texture_modules_still_keep_agree():
    """The block encoder's qualities, the mip filters and the DDS headers are named here too; the
    modules that implement them (another part of issue 19) keep their own copies until they
    read these: the names must agree."""
    from normaltools import mips
    from normaltools.blocks import encoder
    from normaltools.cli import texture_output

    assert choices.BLOCK_QUALITIES == encoder.QUALITIES
    assert choices.MIP_FILTERS == mips.MIP_FILTERS
    assert tuple(choices.BLOCK_QUALITIES) == texture_output.QUALITY_NAMES
    assert tuple(choices.MIP_FILTERS) == texture_output.MIP_FILTER_NAMES


@pytest.mark.parametrize("name", [name for name in dir(choices) if name.isupper()])
def test_every_choice_has_names_and_words(name):
    table = getattr(choices, name)
    assert len(table) >= 2 and all(isinstance(key, str) and key for key in table)
    if isinstance(table, dict):
        assert all(value not in (None, "") for value in table.values())
