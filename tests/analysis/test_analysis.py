"""Pore-structure metrics: exact ones against independent estimates and known values,
PoreSpy ones against PoreSpy's own results and limits they must reach."""

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

import porosim
from porosim import ParameterError, analysis
from porosim.theory import percus_yevick_g


def spheres_in(box, n, rmin, rmax, seed):
    rng = np.random.default_rng(seed)
    lo, hi = box.bounds
    r = rng.uniform(rmin, rmax, n)
    pos = lo + r[:, None] + rng.random((n, 3)) * (hi - lo - 2 * r[:, None])
    return porosim.Packing(pos, r, box)


@pytest.fixture(scope="module")
def rsa_bed():
    box = porosim.domain("box", lengths=(1e-3,) * 3)
    law = porosim.distribution("uniform", low=30e-6, high=60e-6)
    return porosim.packer("rsa", volume_fraction=0.2).pack(box, law, seed=1), law


# --- porosity profile -------------------------------------------------------------------
@given(n=st.integers(1, 20), bins=st.integers(1, 40), periodic=st.booleans(), seed=st.integers(0, 10**6))
def test_profile_slabs_add_up_to_the_solid_inside(n, bins, periodic, seed):
    L = 1e-4
    box = porosim.Box((L, L, 2 * L), periodic=(True, True, periodic))
    rng = np.random.default_rng(seed)
    p = porosim.Packing(rng.random((n, 3)) * [L, L, 2 * L], rng.uniform(2e-6, 3e-5, n), box)
    prof = analysis.porosity_profile(p, axis="z", bins=bins)
    solid = float(((1 - prof) * box.volume / bins).sum())
    assert solid == pytest.approx(p.volume_fraction * box.volume, rel=1e-3 if not periodic else 1e-12)
    assert prof.attrs["units"] == "1" and prof["z"].attrs["units"] == "m"


def test_profile_of_one_sphere_is_the_segment_formula():
    L = 1e-4
    box = porosim.Box((L,) * 3, periodic=True)
    a = 0.3 * L
    p = porosim.Packing([[0.5 * L, 0.5 * L, 0.5 * L]], [a], box)
    prof = analysis.porosity_profile(p, axis="z", bins=1000)
    z = prof["z"].values - 0.5 * L
    disc = np.where(np.abs(z) < a, math.pi * (a * a - z * z), 0.0)  # cross-section (m2)
    np.testing.assert_allclose(1 - prof.values, disc / L**2, atol=2e-5)


def test_profile_of_the_image_is_porespys(rsa_bed):
    ps = pytest.importorskip("porespy")
    p, _ = rsa_bed
    image = p.to_image(resolution=64)
    for axis, dim in (("z", 0), ("y", 1), ("x", 2)):
        ours = analysis.porosity_profile(image, axis=axis)
        theirs = ps.metrics.porosity_profile(analysis.porespy_image(image), axis=dim)
        np.testing.assert_allclose(ours.values, theirs.porosity, rtol=0, atol=1e-12)
    # and the exact profile is what the image converges to: within voxel error at 64^3,
    # closer with the partial-volume image at 128^3
    exact = analysis.porosity_profile(p, axis="z", bins=64)
    coarse = analysis.porosity_profile(image, axis="z")
    assert np.abs(exact.values - coarse.values).max() < 0.02
    fine = analysis.porosity_profile(p.to_image(resolution=128, partial_volume=True), axis="z")
    fine64 = fine.coarsen(z=2).mean()
    assert np.abs(exact.values - fine64.values).max() < 0.004


def test_profile_in_a_curved_domain_uses_the_domain_volume():
    L = 1e-3
    dom = porosim.domain("hemisphere", lengths=(L, L, L), radii=(0.4 * L, 0.4 * L))
    empty = porosim.Packing(np.zeros((0, 3)), [], dom)
    assert np.allclose(analysis.porosity_profile(empty, axis="x", bins=10).values, 1.0)
    one = porosim.Packing([[0.5 * L, 0.5 * L, 0.5 * L]], [0.05 * L], dom)
    prof = analysis.porosity_profile(one, axis="x", bins=10)
    slab = L * L * L / 10 - 2 * 0  # middle slabs lie between the hemispheres: a full slab
    assert 1 - prof.values[4] == pytest.approx(0.5 * 4 / 3 * math.pi * (0.05 * L) ** 3 / slab, rel=0.01)


# --- specific surface -------------------------------------------------------------------
def test_specific_surface_of_non_overlapping_spheres_is_exact(rsa_bed):
    p, _ = rsa_bed
    assert len(p.overlaps()[0]) == 0
    s = analysis.specific_surface(p)
    assert float(s) == pytest.approx(np.sum(4 * math.pi * p.radii**2) / p.domain.volume, rel=1e-14)
    assert s.attrs["units"] == "m-1"


def test_specific_surface_agrees_with_marching_cubes(rsa_bed):
    skimage = pytest.importorskip("skimage")
    from skimage import measure
    p, _ = rsa_bed
    im = p.to_image(resolution=160, partial_volume=True)
    frac = np.pad(im.values, 1)  # close the surfaces of spheres touching the walls
    verts, faces, _, _ = measure.marching_cubes(frac, level=0.5, spacing=(im.attrs["voxel_size"],) * 3)
    area = measure.mesh_surface_area(verts, faces)
    assert area / p.domain.volume == pytest.approx(float(analysis.specific_surface(p)), rel=0.03)


@settings(max_examples=25)
@given(r1=st.floats(1.0, 3.0), r2=st.floats(1.0, 3.0), t=st.floats(0.05, 0.95))
def test_buried_caps_of_an_overlapping_pair(r1, r2, t):
    """Against points spread evenly on both surfaces, kept where outside the other sphere."""
    d = abs(r1 - r2) + t * (r1 + r2 - abs(r1 - r2))
    box = porosim.Box((20.0,) * 3, periodic=True)
    p = porosim.Packing([[10.0, 10.0, 10.0], [10.0 + d, 10.0, 10.0]], [r1, r2], box)
    n = 200_000
    k = np.arange(n) + 0.5
    u = 1 - 2 * k / n                      # Fibonacci sphere: even points on the surface
    az = math.pi * (1 + 5**0.5) * k
    unit = np.column_stack([np.sqrt(1 - u * u) * np.cos(az), np.sqrt(1 - u * u) * np.sin(az), u])
    c1, c2 = p.positions
    a1 = np.mean(np.linalg.norm(c1 + r1 * unit - c2, axis=1) >= r2) * 4 * math.pi * r1**2
    a2 = np.mean(np.linalg.norm(c2 + r2 * unit - c1, axis=1) >= r1) * 4 * math.pi * r2**2
    got = float(analysis.specific_surface(p)) * box.volume
    assert got == pytest.approx(a1 + a2, rel=2e-3, abs=1e-3)


# --- g(r) -------------------------------------------------------------------------------
def test_percus_yevick_reference_has_its_closed_form_contact_value():
    for phi in (0.05, 0.2, 0.35, 0.45):
        g = percus_yevick_g(1.0 + 1e-12, 1.0, phi)
        assert g == pytest.approx((1 + phi / 2) / (1 - phi) ** 2, rel=1e-6)
    assert percus_yevick_g(0.99, 1.0, 0.3) == 0.0
    assert abs(percus_yevick_g(6.0, 1.0, 0.3) - 1) < 2e-3
    # low density: g = 1 + rho V_lens(r) to first order (r between 1 and 2 diameters)
    r = np.array([1.2, 1.5, 1.8])
    phi = 0.005
    lens = math.pi / 12 * (4 + r) * (2 - r) ** 2
    np.testing.assert_allclose(percus_yevick_g(r, 1.0, phi), 1 + 6 * phi / math.pi * lens, atol=3e-4)


def test_g_of_an_ideal_gas_is_one_and_the_tree_matches_all_pairs():
    rng = np.random.default_rng(0)
    L = 1e-3
    cell = porosim.Box((L,) * 3, periodic=True)
    p = porosim.Packing(rng.random((400, 3)) * L, np.full(400, 1e-6), cell)
    g = analysis.radial_distribution(p, r_max=2e-4, bins=8)
    from porosim.neighbors import minimum_image
    dist = []
    for i in range(len(p)):
        d = np.linalg.norm(minimum_image(p.positions - p.positions[i], np.full(3, L), (True,) * 3), axis=1)
        dist.extend(d[(d > 0) & (d <= 2e-4)])
    edges = np.linspace(0, 2e-4, 9)
    hist, _ = np.histogram(dist, edges)
    shell = 4 / 3 * math.pi * np.diff(edges**3)
    np.testing.assert_allclose(g.values, hist / (len(p) * len(p) / L**3 * shell), rtol=1e-12)
    walls = porosim.Packing(rng.random((20000, 3)) * L, np.full(20000, 1e-6), porosim.Box((L,) * 3))
    g = analysis.radial_distribution(walls, r_max=1e-4, bins=10)
    assert g.attrs["n_reference"] < len(walls)
    assert np.abs(g.values[3:] - 1).max() < 0.05  # minus sampling: no wall bias


@pytest.fixture(scope="module")
def rsa_cell():
    a = 25e-6
    cell = porosim.domain("box", lengths=(2e-3,) * 3, periodic=(True, True, True))
    return porosim.packer("rsa", volume_fraction=0.1).pack(cell, porosim.FixedRadius(a), seed=2), 2 * a


def test_g_of_rsa_against_its_low_density_expansion_and_percus_yevick(rsa_cell):
    """RSA's g(r) to first order in density is 1 + (2/3) rho V_lens(r) (docs/analysis.md
    derives it; the equilibrium fluid has 1 + rho V_lens), zero beyond two diameters.
    Tolerance: 4 standard deviations of the pair count plus the second-order term, bounded
    by 5 phi^2 (the equilibrium one is 4 phi^2 at contact)."""
    p, d = rsa_cell
    g = analysis.radial_distribution(p, r_max=3 * d, bins=30)
    r = g["r"].values / d
    w = r[1] - r[0]
    keep = r - w / 2 >= 1.0
    rho = g.attrs["number_density"] * d**3
    sub = r[:, None] + (np.arange(16)[None, :] + 0.5) / 16 * w - w / 2   # bin averages
    lens = np.where(sub < 2, math.pi / 12 * (4 + sub) * np.clip(2 - sub, 0, None) ** 2, 0.0)
    first = ((1 + 2 / 3 * rho * lens) * sub**2).sum(1) / (sub**2).sum(1)
    count = g.attrs["n_reference"] * rho * 4 / 3 * math.pi * ((r + w / 2) ** 3 - (r - w / 2) ** 3)
    sigma = np.sqrt(2 * first / count)   # each pair is counted from both ends
    phi = p.volume_fraction
    tol = 4 * sigma + 5 * phi**2
    assert np.all(np.abs(g.values - first)[keep] <= tol[keep]), np.c_[r, g.values, first, tol][keep]
    # RSA is less ordered than the equilibrium fluid at contact, and like it further out
    py = percus_yevick_g(sub.ravel() * d, d, phi).reshape(sub.shape)
    py = (py * sub**2).sum(1) / (sub**2).sum(1)
    near = keep & (r < 1.3)
    assert np.all(g.values[near] < py[near])
    far = r > 2.2
    assert np.abs(g.values[far] - py[far]).max() < 4 * sigma[far].max() + 0.01


def test_g_parameters_are_checked(rsa_cell):
    p, d = rsa_cell
    with pytest.raises(ParameterError, match="r_max"):
        analysis.radial_distribution(p, r_max=1.5e-3)
    with pytest.raises(ParameterError, match="bins"):
        analysis.radial_distribution(p, bins=0)


# --- coordination and radii -------------------------------------------------------------
def test_coordination_histogram_counts_the_contact_graph():
    cell = porosim.Box((6e-4,) * 3, periodic=True)
    a = 1e-4
    x = (np.arange(3) + 0.5) * 2 * a
    pos = np.stack(np.meshgrid(x, x, x, indexing="ij"), -1).reshape(-1, 3)  # simple cubic
    p = porosim.Packing(pos, np.full(27, a), cell, info={"contact_tolerance": 1e-9})
    h = analysis.coordination_histogram(p)
    assert int(h.sum()) == 27 and int(h.sel(coordination=6)) == 27
    assert h.attrs["mean"] == 6.0
    p2 = p[np.arange(20)]
    h2 = analysis.coordination_histogram(p2)
    g = p2.contacts()
    assert h2.attrs["mean"] == pytest.approx(2 * g.number_of_edges() / 20)
    assert list(h2.values) == list(np.bincount([d for _, d in g.degree()]))


def test_radius_statistics_against_the_law(rsa_bed):
    p, law = rsa_bed
    ds = analysis.radius_statistics(p, law=law, bins=10)
    widths = np.diff(ds["radius"].values)[0]
    assert float((ds["density"] * widths).sum()) == pytest.approx(1.0)
    assert ds["pdf"].attrs["units"] == "m-1"
    # RSA favours small spheres as it fills: the law is still recognisable at 0.2
    assert float(ds["ks_statistic"]) < 0.15
    wrong = porosim.distribution("uniform", low=40e-6, high=60e-6)
    assert float(analysis.radius_statistics(p, law=wrong)["ks_pvalue"]) < 1e-6


# --- PoreSpy on the image ---------------------------------------------------------------
def test_pore_size_distribution_is_a_distribution(rsa_bed):
    pytest.importorskip("porespy")
    p, _ = rsa_bed
    psd = analysis.pore_size_distribution(p, resolution=40, bins=12)
    width = np.diff(psd["pore_radius"].values)[0]
    assert float((psd["pdf"] * width).sum()) == pytest.approx(1.0, rel=1e-6)
    assert np.all(np.diff(psd["cdf"].values) <= 1e-12)          # PoreSpy's cdf: fraction >= size
    assert psd["pore_radius"].attrs["units"] == "m"
    assert psd["pore_radius"].values.max() < 0.5e-3            # no pore wider than the box


def test_tortuosity_is_one_in_an_empty_box_and_above_one_in_a_bed(rsa_bed):
    pytest.importorskip("porespy")
    p, _ = rsa_bed
    empty = porosim.Packing(np.zeros((0, 3)), [], p.domain)
    t0 = analysis.tortuosity(empty, axis="x", resolution=24)
    assert float(t0["tortuosity"]) == pytest.approx(1.0, abs=1e-3)
    assert float(t0["formation_factor"]) == pytest.approx(1.0, abs=1e-3)
    t = analysis.tortuosity(p, axis="z", resolution=40)
    assert 1.0 < float(t["tortuosity"]) < 2.0
    eps = float(t["effective_porosity"])
    assert float(t["formation_factor"]) == pytest.approx(float(t["tortuosity"]) / eps, rel=1e-6)


def test_snow_network_is_an_openpnm_network_in_metres(rsa_bed):
    pytest.importorskip("porespy")
    op = pytest.importorskip("openpnm")
    p, _ = rsa_bed
    net = analysis.extract_network(p, resolution=40)
    assert isinstance(net, op.network.Network)
    assert net.Np > 10 and net.Nt > net.Np
    inner = net["pore.coords"][~net["pore.boundary"]]
    assert inner.min() >= 0 and inner.max() <= 1e-3
    assert np.allclose(inner.mean(axis=0), 5e-4, atol=1e-4)


def test_snow_pore_of_a_known_place_lands_there():
    """A cubic cell of touching spheres (simple cubic) has one pore at each cube centre."""
    pytest.importorskip("porespy")
    a = 1e-4
    L = 6 * a
    x = np.arange(4) * 2 * a
    pos = np.stack(np.meshgrid(x, x, x, indexing="ij"), -1).reshape(-1, 3)
    box = porosim.Box((L,) * 3)
    p = porosim.Packing(pos, np.full(len(pos), a), box)
    net = analysis.extract_network(p, resolution=60)
    inner = net["pore.coords"][~net["pore.boundary"]]
    centres = np.stack(np.meshgrid(*(np.arange(3) * 2 * a + a,) * 3, indexing="ij"), -1).reshape(-1, 3)
    nearest = np.min(np.linalg.norm(inner[:, None, :] - centres[None], axis=2), axis=1)
    assert len(inner) == 27 and nearest.max() < 0.1 * a


def test_missing_extra_names_the_install_command(monkeypatch, rsa_bed):
    monkeypatch.setitem(sys.modules, "porespy", None)
    with pytest.raises(ImportError, match=r"pip install porosim\[analysis\]"):
        analysis.tortuosity(rsa_bed[0], resolution=8)


def test_importing_porosim_and_its_analysis_imports_no_heavy_library():
    code = textwrap.dedent("""
        import sys
        import porosim
        p = porosim.Packing([[5e-5] * 3], [1e-5], porosim.Box((1e-4,) * 3))
        porosim.analysis.porosity_profile(p, axis="z")
        porosim.analysis.specific_surface(p)
        import porosim.plot, porosim.exchange, porosim.image
        p.to_image(resolution=8)
        heavy = {"porespy", "pyvista", "matplotlib", "vtk", "vtkmodules", "openpnm", "skimage"}
        loaded = sorted(heavy & {m.split(".")[0] for m in sys.modules})
        assert not loaded, loaded
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr


@given(n=st.integers(2, 60), periodic=st.tuples(*(st.booleans(),) * 3),
       frac=st.floats(0.05, 0.5), nbins=st.integers(1, 12), seed=st.integers(0, 10**6))
def test_pair_histogram_kernel_matches_all_pairs(n, periodic, frac, nbins, seed):
    from porosim._pair_histogram import pair_histogram
    from porosim.neighbors import minimum_image
    rng = np.random.default_rng(seed)
    lengths = rng.uniform(1.0, 3.0, 3)
    x = rng.random((n, 3)) * lengths
    ref = rng.random(n) < 0.7
    r_max = frac * lengths.min()
    got = pair_histogram(x, lengths, periodic, ref, r_max, nbins)
    want = np.zeros(nbins, np.int64)
    for i in np.flatnonzero(ref):
        d = np.linalg.norm(minimum_image(x - x[i], lengths, periodic), axis=1)
        d = d[(np.arange(n) != i) & (d < r_max)]
        want += np.bincount(np.minimum((d * nbins / r_max).astype(int), nbins - 1), minlength=nbins)
    assert np.array_equal(got, want)
