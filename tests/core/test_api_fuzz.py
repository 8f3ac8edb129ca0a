"""A seeded fuzzer of the public Document API (issue 14; docs/reliability.md, API and history).

10,000 calls, valid and invalid mixed, on a small block: every error is an
SdeformError, a refused call changes nothing (state, positions, history),
the document saves and reopens equal along the way, and undoing everything
gives the rest mesh bit for bit.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

import sdeform
import sdeform.shapes
from sdeform import session
from sdeform.errors import SdeformError
from sdeform_test_support import key_values, snapshot

N_CALLS = 10_000
BAD = [float("nan"), float("inf"), -float("inf"), 1e300, -1.0, 0.0, 1e-300, "a", None, True, 3.5, [1, 2],
       np.array([1.0, 2.0, 3.0]), {}, (), 2**63, -2**70, b"x", object()]




class Fuzzer:
    def __init__(self, seed: int):
        self.rng = np.random.default_rng(seed)
        self.doc = sdeform.Document(sdeform.shapes.block(divisions=(12, 3, 3)), n_frames=8)
        self.tokens = 0

    # -- random values, valid or not ---------------------------------------------

    def chance(self, p: float) -> bool:
        return self.rng.random() < p

    def bad(self):
        return BAD[int(self.rng.integers(len(BAD)))]

    def number(self, low, high, bad=0.15):
        if self.chance(bad):
            return self.bad()
        return float(self.rng.uniform(low, high))

    def curve_id(self):
        ids = list(self.doc.curves)
        if not ids or self.chance(0.1):
            return self.bad() if self.chance(0.5) else int(self.rng.integers(-2, 50))
        return ids[int(self.rng.integers(len(ids)))]

    def index(self, cid):
        curve = self.doc.curves.get(cid) if isinstance(cid, int) else None
        if curve is None or self.chance(0.1):
            return self.bad() if self.chance(0.5) else int(self.rng.integers(-2, 8))
        return int(self.rng.integers(curve.n_points))

    def point(self, spread=1.0):
        if self.chance(0.1):
            return self.bad()
        return self.rng.normal(scale=spread, size=3) * [1.5, 0.4, 0.4]

    def rotation(self):
        if self.chance(0.1):
            return self.bad() if self.chance(0.5) else self.rng.normal(size=(3, 3))
        axis = self.rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = self.rng.uniform(-0.6, 0.6)
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K

    def time(self):
        """A key time: often one of the document's keys, else a round or random time, or a bad value."""
        keys = list(self.doc.keys)
        roll = self.rng.random()
        if keys and roll < 0.4:
            return keys[int(self.rng.integers(len(keys)))]
        if roll < 0.85:
            return float(self.rng.choice([0.0, 0.5, 1.0, 2.0])) if self.chance(0.5) else float(self.rng.uniform(0, 3))
        return self.bad()

    def drag(self):
        roll = self.rng.random()
        if roll < 0.5:
            return None
        if roll < 0.9:
            return f"drag-{self.tokens // 5}"
        return self.bad()

    # -- one call ------------------------------------------------------------------

    def call(self):
        """A random API call as (name, thunk)."""
        d, r = self.doc, self.rng
        kind = int(r.integers(17))
        if kind == 0 and len(d.curves) >= 5:
            kind = 1  # a few curves at a time keep each call cheap
        if kind == 0 or not d.curves:
            y = r.uniform(-0.3, 0.3)
            x0 = r.uniform(-1.8, 0.5)
            points = np.array([[x0, y, 0.0], [x0 + 0.6, y, 0.05], [x0 + 1.2, y, 0.0]])
            if self.chance(0.15):
                points = self.bad() if self.chance(0.5) else points[:1]
            n_frames = None if self.chance(0.7) else (int(r.integers(1, 12)) if self.chance(0.8) else self.bad())
            return "add_handle", lambda: d.add_handle("polyline", points=points, n_frames=n_frames)
        cid = self.curve_id()
        if kind == 1:
            return "delete_curve", lambda: d.delete_curve(cid)
        if kind in (2, 3):
            i, p, drag = self.index(cid), self.point(0.3), self.drag()
            self.tokens += 1
            i = i if getattr(type(i), "__hash__", None) else "unhashable"
            moves = {i: p} if not self.chance(0.05) else self.bad()
            return "move_control_points", lambda: d.move_control_points(cid, moves, drag=drag,
                                                                          posed=bool(r.integers(2)))
        if kind == 4:
            i, a, s = self.index(cid), self.number(-3, 3), self.number(0.5, 4)
            return "set_twist", lambda: d.set_twist(cid, i, a, s, drag=self.drag())
        if kind == 5:
            axis = ["both", "v", "w", "x", 1][int(r.integers(5))]
            i, f, s = self.index(cid), self.number(0.3, 2.5), self.number(0.5, 4)
            return "set_scale", lambda: d.set_scale(cid, i, f, s, axis=axis)
        if kind == 6:
            R, t = self.rotation(), self.point(0.2)
            return "transform_curve", lambda: d.transform_curve(cid, R, t, drag=self.drag())
        if kind == 7:
            i, R = self.index(cid), self.rotation()
            return "rotate_joint", lambda: d.rotate_joint(cid, i, R)
        if kind == 8:
            other = self.curve_id()
            a, b = (cid, self.index(cid)), (other, self.index(other))
            if self.chance(0.05):
                a = self.bad()
            return ("link", lambda: d.link(a, b)) if r.random() < 0.7 else ("unlink", lambda: d.unlink(a, b))
        if kind == 9:
            other = self.curve_id()
            return "merge_curves", lambda: d.merge_curves(cid, other)
        if kind == 10:
            scheme = ["gaussian", "rings", "nope", 3][int(r.integers(4))]
            params = {"sigma_scale": self.number(0.2, 3)} if scheme == "gaussian" else {}
            if scheme == "rings" and self.chance(0.5):
                params = {"max_rings": int(r.integers(-1, 10)) if self.chance(0.8) else self.bad()}
            return "set_blend", lambda: d.set_blend(cid, scheme, **params)
        if kind == 11:
            params = {"tangent_scale": self.number(0, 1)} if self.chance(0.7) else {}
            enabled = bool(r.integers(2)) if self.chance(0.9) else self.bad()
            return "set_constraint", lambda: d.set_constraint(cid, "rigid-segments", enabled, **params)
        if kind in (12, 13):
            return ("undo", d.undo) if r.random() < 0.6 else ("redo", d.redo)
        if kind == 14:
            t, u, which = self.time(), self.time(), int(r.integers(4))
            if which == 0:
                return "set_key", lambda: d.set_key(t)
            if which == 1:
                return "delete_key", lambda: d.delete_key(t)
            if which == 2:
                return "move_key", lambda: d.move_key(t, u, drag=self.drag())
            return "apply_pose", lambda: d.apply_pose(t)
        if kind == 15:
            t = self.time()
            return ("pose_at", lambda: d.pose_at(t)) if r.random() < 0.5 else ("positions_at", lambda: d.positions_at(t))
        inner = [self.call() for _ in range(int(r.integers(1, 3)))]
        fail = self.chance(0.3)

        def grouped():
            with d.macro("Fuzz group"):
                for _, thunk in inner:
                    thunk()
                if fail:
                    raise sdeform.CommandError("fuzz: abandon the group")
        return "macro", grouped


def test_ten_thousand_random_calls_raise_only_sdeform_errors_and_refusals_change_nothing():
    fuzz = Fuzzer(seed=14)
    doc = fuzz.doc
    started = time.process_time()
    refused, kinds = 0, {}
    for step in range(N_CALLS):
        name, thunk = fuzz.call()
        before = snapshot(doc)[:-1]
        try:
            thunk()
        except SdeformError:
            refused += 1
            kinds[name] = kinds.get(name, 0) + 1
            assert snapshot(doc)[:-1] == before, f"call {step} ({name}) was refused but changed the document"
        except Exception as exc:  # pragma: no cover - what the test is for
            pytest.fail(f"call {step} ({name}) raised {type(exc).__name__}: {exc}")
        if step % 1000 == 999:
            reopened = session.loads_session(session.dumps_session(doc))
            assert np.array_equal(reopened.positions, doc.positions)
            assert list(reopened.curves) == list(doc.curves) and reopened.links == doc.links
            assert key_values(reopened) == key_values(doc)
    assert np.isfinite(doc.positions).all()
    assert 0.2 * N_CALLS < refused < 0.8 * N_CALLS, (refused, kinds)  # a mix of both
    while doc.can_undo:
        doc.undo()
    assert np.array_equal(doc.positions, doc.mesh.vertices)
    assert not doc.curves
    assert time.process_time() - started < 150  # about 45 s of CPU on a 2026 laptop core
