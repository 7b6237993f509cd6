"""A quick, seeded round of the readers' fuzzer (tests/fuzz_readers.py; run that file for longer
rounds): every mutated file is either read into a valid result or refused with one of the
package's errors naming it, and nothing reaches standard error."""

from __future__ import annotations

import pytest

import fuzz_readers


def test_every_seed_file_is_read(tmp_path, capfd):
    """The fuzzer's valid files of every format are read: the checks refuse only corruption."""
    seeds = fuzz_readers.seed_files(tmp_path)
    assert {path.suffix for path in seeds} >= {".png", ".jpg", ".tif", ".exr", ".tga", ".dds", ".ktx", ".glb",
                                              ".gltf", ".obj", ".ply"}
    assert [fuzz_readers.read_and_check(path) for path in seeds] == ["ok"] * len(seeds)
    assert capfd.readouterr().err == ""


@pytest.mark.stability
def test_fuzzed_files_are_read_or_refused_cleanly(tmp_path, capfd):
    counts, findings = fuzz_readers.fuzz(600, 2026, tmp_path)
    assert findings == []
    assert sum(counts.values()) == 600
    outcomes = {outcome for _, outcome in counts}
    assert outcomes == {"ok", "refused"}  # mutants of both kinds were met
    assert capfd.readouterr().err == ""  # no native library line, no warning
