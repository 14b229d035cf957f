"""Pictures: matplotlib quick looks and PyVista renders off screen, written as real PNGs
that show something (not a blank frame); ``porosim info FILE --plot`` writes them."""

import numpy as np
import pytest

import porosim


@pytest.fixture(scope="module")
def bed():
    box = porosim.domain("box", lengths=(1e-3,) * 3)
    law = porosim.distribution("uniform", low=40e-6, high=70e-6)
    p = porosim.packer("rsa", volume_fraction=0.15).pack(box, law, seed=4)
    return p


def png(path):
    import matplotlib.image
    img = matplotlib.image.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    return img


def test_overview_has_three_panels_with_content(tmp_path, bed):
    import matplotlib
    matplotlib.use("Agg")
    fig = porosim.plot.overview(bed, law=porosim.distribution("uniform", low=40e-6, high=70e-6))
    axes = [a for a in fig.axes if a.get_label() != "<colorbar>"]
    slab, hist, prof = axes[:3]
    assert len(slab.collections[0].get_paths()) > 10              # circles of the cut
    assert len(hist.patches) == 30 and len(hist.lines) == 1       # bars and the law's pdf
    x, y = prof.lines[0].get_data()
    assert np.all((0 <= y) & (y <= 1)) and len(x) == 100
    fig.savefig(tmp_path / "o.png")
    img = png(tmp_path / "o.png")
    assert img[..., :3].std() > 0.05


def test_slab_position_is_checked(bed):
    with pytest.raises(porosim.ParameterError, match="position"):
        porosim.plot.slab(bed, axis="x", position=2e-3)


def test_pyvista_renders_of_bed_and_contacts(tmp_path, bed):
    pytest.importorskip("pyvista")
    a = png(porosim.plot.render_bed(bed, tmp_path / "bed.png", window_size=(400, 300)))
    b = png(porosim.plot.render_contacts(bed, tmp_path / "graph.png", tolerance=2e-5,
                                         window_size=(400, 300)))
    for img in (a, b):
        rgb = img[..., :3].reshape(-1, 3)
        assert len(np.unique(np.round(rgb, 2), axis=0)) > 20   # shaded spheres, not a blank frame


def test_flow_render_of_an_lbm_result(tmp_path):
    pytest.importorskip("pyvista")
    L = 1e-4
    cell = porosim.Box((L,) * 3, periodic=True)
    p = porosim.Packing([[L / 2] * 3], [0.3 * L], cell)
    ds = porosim.Scene(p, effects=["flow"], lbm={"resolution": 16, "tolerance": 1e-4}).run()
    grid = porosim.plot.flow_grid(ds)
    assert grid.n_cells == 16**3
    speed = grid.cell_data["speed"].reshape(16, 16, 16)
    assert speed.max() > 0 and np.all(speed[ds["solid"].values == 1] == 0)
    png(porosim.plot.render_flow(ds, tmp_path / "flow.png", packing=p, window_size=(400, 300)))
    import matplotlib
    matplotlib.use("Agg")
    ax = porosim.plot.flow_slice(ds, axis="y")
    ax.figure.savefig(tmp_path / "slice.png")
    png(tmp_path / "slice.png")


def test_info_plot_writes_the_pictures(tmp_path, bed, capsys):
    from porosim.cli import main
    path = tmp_path / "bed.nc"
    bed.write(path)
    assert main(["info", str(path), "--plot"]) == 0
    out = capsys.readouterr().out
    assert "bed_overview.png" in out
    png(tmp_path / "bed_overview.png")
    try:
        import pyvista  # noqa: F401
    except ImportError:
        return
    png(tmp_path / "bed_bed.png")
    png(tmp_path / "bed_contacts.png")
