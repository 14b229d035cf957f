"""A mutable Packing keeps its invariants after any sequence of slices, extends, copies
and round trips (hypothesis RuleBasedStateMachine)."""

import numpy as np
import pytest
from hypothesis import settings, strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from porosim import Packing, ParameterError
from porosim.testing import packings


class PackingMachine(RuleBasedStateMachine):
    def __init__(self):
        super().__init__()
        self.p = None

    @rule(q=packings(max_spheres=8))
    def start(self, q):
        self.p = q
        self.shadow_radii = q.radii.copy()

    @precondition(lambda self: self.p is not None)
    @rule(data=st.data())
    def take_mask(self, data):
        mask = np.array(data.draw(st.lists(st.booleans(), min_size=len(self.p), max_size=len(self.p))), bool)
        self.p = self.p[mask]
        self.shadow_radii = self.shadow_radii[mask]

    @precondition(lambda self: self.p is not None)
    @rule(q=packings(max_spheres=5))
    def extend(self, q):
        if q.domain != self.p.domain:  # issue 15 item 8: another domain is refused, p unchanged
            with pytest.raises(ParameterError, match="other.domain="):
                self.p.extend(q)
            q = Packing(q.positions, q.radii, self.p.domain, info=q.info, arrays=q.arrays)
        self.p.extend(q)
        self.shadow_radii = np.concatenate([self.shadow_radii, q.radii])

    @precondition(lambda self: self.p is not None and len(self.p) > 0)
    @rule(data=st.data())
    def tamper(self, data):
        """Issue 15 item 6: what is handed out cannot change the packing, and the setters
        refuse NaN, infinities, radii <= 0 and wrong shapes (the packing is then unchanged)."""
        p = self.p
        with pytest.raises(ValueError, match="read-only"):
            p.positions[0, 0] = np.nan
        with pytest.raises(ValueError, match="read-only"):
            p.radii[:] = -1.0
        ds = p.to_dataset()
        ds["radii"].values[:] = -1.0
        ds["positions"].values[:] = np.nan
        bad = data.draw(st.sampled_from([np.nan, np.inf, -np.inf, 0.0, -1e-6]))
        radii = p.radii.copy()
        radii[data.draw(st.integers(0, len(p) - 1))] = bad
        with pytest.raises(ParameterError, match="radii"):
            p.radii = radii
        with pytest.raises(ParameterError, match="radii has wrong shape"):
            p.radii = np.ones(len(p) + 1)
        pos = p.positions.copy()
        if np.isfinite(bad):
            bad = np.nan
        pos[data.draw(st.integers(0, len(p) - 1)), data.draw(st.integers(0, 2))] = bad
        with pytest.raises(ParameterError, match="positions contain NaN or infinite"):
            p.positions = pos
        new = p.radii * data.draw(st.floats(0.5, 2.0))
        p.radii = new
        self.shadow_radii = new.copy()

    @precondition(lambda self: self.p is not None)
    @rule()
    def round_trip(self):
        q = Packing.from_dict(self.p.as_dict())
        assert q == self.p
        self.p = Packing.from_atoms(q.to_atoms())

    @precondition(lambda self: self.p is not None)
    @rule()
    def copy(self):
        c = self.p.copy()
        assert c == self.p
        self.p = c

    @invariant()
    def consistent(self):
        if self.p is None:
            return
        n = len(self.p)
        assert self.p.positions.shape == (n, 3)
        assert np.array_equal(self.p.radii, self.shadow_radii)
        assert all(len(v) == n for v in self.p.arrays.values())
        g = self.p.contacts(0.0)
        assert g.number_of_nodes() == n


PackingMachine.TestCase.settings = settings(max_examples=25, stateful_step_count=8, deadline=None)
TestPackingMachine = PackingMachine.TestCase
