"""``porosim run``'s ``[output] formats``: checked with the rest of the scene before any
work, naming what is wrong and the formats this scene can write."""

from __future__ import annotations

import pytest

from porosim.cli import main

SCENE = '''[packing]
packer = "rsa"
seed = 0
[packing.domain]
name = "box"
lengths = ["0.2 mm", "0.2 mm", "0.2 mm"]
[packing.radii]
name = "uniform"
low = "20 um"
high = "30 um"
[packing.params]
volume_fraction = 0.1
'''


@pytest.mark.parametrize("output, message", [
    ('formats = ["vti"]', "'vti' cannot be written by this scene: its formats are vtp"),
    ('formats = "vtp"', "formats = 'vtp' is invalid: must be a list"),
    ('colour = "red"', "unknown key(s) colour: allowed are folder and formats"),
    ('folder = ""', "folder = '' is invalid"),
])
def test_bad_output_table_is_refused_before_any_work(tmp_path, capsys, output, message):
    (tmp_path / "s.toml").write_text(SCENE + "[output]\n" + output + "\n")
    assert main(["run", str(tmp_path / "s.toml"), "-o", str(tmp_path / "out"), "-q"]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_vtp_of_a_packing_without_effects(tmp_path, capsys):
    import porosim
    (tmp_path / "s.toml").write_text(SCENE + '[output]\nformats = ["vtp"]\n')
    assert main(["run", str(tmp_path / "s.toml"), "-o", str(tmp_path / "out"), "-q"]) == 0
    bed = porosim.Packing.read(tmp_path / "out" / "packing.nc")
    back = porosim.Packing.read(tmp_path / "out" / "packing.vtp")
    assert len(bed) > 5 and (back.positions == bed.positions).all() and (back.radii == bed.radii).all()
