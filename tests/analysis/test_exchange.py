"""Files other tools open, each read back by a real reader (VTK and PyVista, ASE, LAMMPS
itself and an independent parse of its data format) and by porosim; unknown suffixes are
refused."""

import numpy as np
import pytest
from hypothesis import given, settings

import porosim
from porosim import FileFormatError, Packing, ParameterError
from porosim.testing import packings


@pytest.fixture
def bed():
    box = porosim.Box((1e-3, 2e-3, 3e-3), origin=(1e-3, 0, -1e-3), periodic=(True, False, False))
    rng = np.random.default_rng(3)
    n = 40
    lo, hi = box.bounds
    pos = lo + rng.random((n, 3)) * (hi - lo)
    rad = rng.uniform(2e-5, 8e-5, n)
    return Packing(pos, rad, box, info={"packer": "test", "seed": 3},
                   arrays={"temperature": rng.uniform(300, 400, n), "face_xmin": rng.random(n) < 0.3})


@pytest.mark.parametrize("suffix", [".vtp", ".xyz", ".extxyz", ".data", ".lmp", ".csv", ".npy", ".nc"])
def test_every_format_reads_back(tmp_path, bed, suffix):
    path = tmp_path / f"bed{suffix}"
    bed.write(path)
    domain = bed.domain if suffix == ".npy" else None
    q = Packing.read(path, domain=domain)
    assert len(q) == len(bed)
    assert q.domain == bed.domain
    rtol = 1e-7 if suffix in (".xyz", ".extxyz") else 0  # ASE prints 8 decimals (in Å)
    np.testing.assert_allclose(q.positions, bed.positions, rtol=rtol, atol=1e-15 if rtol else 0)
    np.testing.assert_allclose(q.radii, bed.radii, rtol=rtol)


def test_vtp_round_trip_is_exact_with_arrays_and_info(tmp_path, bed):
    bed.write(tmp_path / "bed.vtp")
    q = Packing.read(tmp_path / "bed.vtp")
    assert np.array_equal(q.positions, bed.positions) and np.array_equal(q.radii, bed.radii)
    assert q.info == bed.info
    assert np.array_equal(q.arrays["temperature"], bed.arrays["temperature"])
    assert np.array_equal(q.arrays["face_xmin"].astype(bool), bed.arrays["face_xmin"])


@settings(max_examples=15)
@given(packings())
def test_vtp_round_trip_property(tmp_path_factory, p):
    path = tmp_path_factory.mktemp("vtp") / "p.vtp"
    p.write(path)
    q = Packing.read(path)
    assert np.array_equal(q.positions, p.positions) and np.array_equal(q.radii, p.radii)
    assert q.domain == p.domain and q.info == p.info


def test_vtp_opens_in_vtk_and_pyvista(tmp_path, bed):
    vtk = pytest.importorskip("vtk")
    from vtk.util.numpy_support import vtk_to_numpy
    path = tmp_path / "bed.vtp"
    bed.write(path)
    reader = vtk.vtkXMLPolyDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    poly = reader.GetOutput()
    assert poly.GetNumberOfPoints() == len(bed) and poly.GetNumberOfVerts() == len(bed)
    np.testing.assert_array_equal(vtk_to_numpy(poly.GetPoints().GetData()), bed.positions)
    np.testing.assert_array_equal(vtk_to_numpy(poly.GetPointData().GetArray("radius")), bed.radii)
    np.testing.assert_array_equal(vtk_to_numpy(poly.GetPointData().GetArray("diameter")), 2 * bed.radii)
    pv = pytest.importorskip("pyvista")
    mesh = pv.read(path)
    np.testing.assert_array_equal(mesh.point_data["temperature"], bed.arrays["temperature"])
    # ParaView's recipe: Glyph filter, sphere of radius 0.5 scaled by "diameter"
    glyphs = mesh.glyph(scale="diameter", orient=False, geom=pv.Sphere(radius=0.5))
    i = int(np.argmax(bed.radii))
    lo, hi = bed.positions[i] - bed.radii[i], bed.positions[i] + bed.radii[i]
    assert np.all(np.asarray(glyphs.bounds).reshape(3, 2)[:, 1] >= hi - 1e-12)
    assert np.all(np.asarray(glyphs.bounds).reshape(3, 2)[:, 0] <= lo + 1e-12)


def test_extxyz_has_the_radius_column_ovito_maps_and_ase_reads(tmp_path, bed):
    import ase.io
    path = tmp_path / "bed.xyz"
    bed.write(path)
    header = path.read_text().splitlines()[1]
    assert "Properties=species:S:1:pos:R:3:radius:R:1" in header  # OVITO: radius -> Radius
    assert 'pbc="T F F"' in header and "Lattice=" in header
    atoms = ase.io.read(path)
    np.testing.assert_allclose(atoms.arrays["radius"] * 1e-10, bed.radii, rtol=1e-7)
    np.testing.assert_allclose(atoms.positions * 1e-10 + bed.domain.bounds[0], bed.positions, rtol=1e-7)
    np.testing.assert_allclose(atoms.cell.lengths() * 1e-10, bed.domain.lengths)


def parse_lammps_sphere(path):
    """An independent reader of the LAMMPS data format (the manual's read_data layout)."""
    lines = [l.split("#")[0].strip() for l in path.read_text().splitlines()[1:]]  # line 1: title
    head, atoms = {}, []
    section = None
    for line in lines:
        if not line:
            continue
        words = line.split()
        if words[0] == "Atoms":
            section = "Atoms"
            continue
        if section is None:
            if words[-1] in ("atoms", "types") or words[-1].endswith("hi"):
                head[" ".join(words[len(words) - (2 if words[-1].endswith("hi") else 1):])] = words
        else:
            atoms.append([float(w) for w in words])
    return head, np.array(atoms)


def test_lammps_data_is_atom_style_sphere(tmp_path, bed):
    path = tmp_path / "bed.data"
    bed.write(path, density=2500.0)
    text = path.read_text()
    assert "Atoms # sphere" in text
    head, atoms = parse_lammps_sphere(path)
    assert int(head["atoms"][0]) == len(bed) and int(head["types"][0]) == 1
    lo, hi = bed.domain.bounds
    for a, name in enumerate("xyz"):
        assert float(head[f"{name}lo {name}hi"][0]) == lo[a] and float(head[f"{name}lo {name}hi"][1]) == hi[a]
    # atom-ID atom-type diameter density x y z (LAMMPS read_data, atom_style sphere)
    assert atoms.shape == (len(bed), 7)
    assert np.array_equal(atoms[:, 0], np.arange(1, len(bed) + 1))
    np.testing.assert_array_equal(atoms[:, 2], 2 * bed.radii)
    assert np.all(atoms[:, 3] == 2500.0)
    np.testing.assert_array_equal(atoms[:, 4:7], bed.positions)


def test_lammps_file_from_elsewhere_needs_no_porosim_header(tmp_path):
    path = tmp_path / "liggghts.data"
    path.write_text("LIGGGHTS data\n\n2 atoms\n1 atom types\n\n0 1e-3 xlo xhi\n0 1e-3 ylo yhi\n"
                    "0 2e-3 zlo zhi\n\nAtoms # sphere\n\n2 1 2e-4 2500 5e-4 5e-4 1e-3\n"
                    "1 1 1e-4 2500 2e-4 2e-4 2e-4\n")
    q = Packing.read(path)
    np.testing.assert_array_equal(q.radii, [5e-5, 1e-4])  # sorted by atom id
    assert np.allclose(q.domain.lengths, [1e-3, 1e-3, 2e-3])
    assert np.all(q.arrays["density"] == 2500)


def test_csv_and_arrays_from_elsewhere(tmp_path):
    box = porosim.Box((1e-3,) * 3)
    (tmp_path / "a.csv").write_text("x,y,z,diameter\n1e-4,2e-4,3e-4,1e-4\n5e-4,5e-4,5e-4,2e-4\n")
    q = Packing.read(tmp_path / "a.csv", domain=box)
    np.testing.assert_array_equal(q.radii, [5e-5, 1e-4])
    with pytest.raises(ParameterError, match="domain"):
        Packing.read(tmp_path / "a.csv")
    np.save(tmp_path / "b.npy", np.ones((3, 3)))
    with pytest.raises(ParameterError, match=r"\(N, 4\)"):
        Packing.read(tmp_path / "b.npy", domain=box)
    p = porosim.Packing.from_array([[1e-4, 2e-4, 3e-4, 5e-5]], box)
    assert len(p) == 1 and p.radii[0] == 5e-5


@pytest.mark.parametrize("name", ["bed.vtk", "bed.h5", "bed", "bed.nc.bak"])
def test_unknown_suffix_is_refused_before_writing(tmp_path, bed, name):
    with pytest.raises(FileFormatError, match=r"\.vtp"):
        bed.write(tmp_path / name)
    assert not list(tmp_path.iterdir())
    bed.write(tmp_path / name, format="netcdf")
    assert Packing.read(tmp_path / name, format="netcdf") == bed


def test_garbage_is_a_file_format_error(tmp_path):
    (tmp_path / "x.vtp").write_text("<VTKFile/>")
    with pytest.raises(FileFormatError):
        Packing.read(tmp_path / "x.vtp")
    (tmp_path / "x.data").write_text("nothing here\n")
    with pytest.raises(FileFormatError, match="Atoms"):
        Packing.read(tmp_path / "x.data")


def _lammps():
    """LAMMPS itself (PyPI wheel ``lammps``; it links MPICH's libmpi, from ``mpich``)."""
    import ctypes
    import glob
    import sys
    lammps = pytest.importorskip("lammps")
    for lib in sorted(glob.glob(f"{sys.prefix}/lib/libmpi.so.*")):
        ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)
    try:
        return lammps.lammps(cmdargs=["-log", "none", "-screen", "none"])
    except OSError as exc:
        pytest.skip(f"LAMMPS library does not load: {exc}")


def test_lammps_itself_reads_the_file(tmp_path, bed):
    lmp = _lammps()
    path = tmp_path / "bed.data"
    bed.write(path, density=2500.0)
    lmp.commands_string(f"units si\natom_style sphere\nboundary p f f\nread_data {path}\n")
    assert lmp.get_natoms() == len(bed)
    ids = np.array(lmp.numpy.extract_atom("id"))
    order = np.argsort(ids)
    x = np.array(lmp.numpy.extract_atom("x"))[order]
    r = np.array(lmp.numpy.extract_atom("radius"))[order]
    m = np.array(lmp.numpy.extract_atom("rmass"))[order]
    np.testing.assert_array_equal(x, bed.positions)
    np.testing.assert_array_equal(r, bed.radii)
    np.testing.assert_allclose(m, 2500.0 * 4 / 3 * np.pi * bed.radii**3, rtol=1e-14)
    lmp.close()


def test_options_belong_to_their_format(tmp_path, bed):
    with pytest.raises(ParameterError, match="density"):
        bed.write(tmp_path / "bed.vtp", density=1000.0)
    with pytest.raises(ParameterError, match="density"):
        bed.write(tmp_path / "bed.data", density=-1.0)
    assert not list(tmp_path.iterdir())
