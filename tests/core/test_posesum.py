"""The per-frame sum (sdeform.posesum): compiled and numpy passes agree to the bit, so do 1 and 2
threads, and a partial update (only the changed curves' vertices) equals a full pass on a fresh
deformer."""

import numpy as np
import pytest

import sdeform
from sdeform.posesum import PoseSum, restrict
from sdeform.shapes import t_shape

TRUNK = [[-2, 0, 0], [-1, 0, 0], [0, 0, 0], [1, 0, 0], [2, 0, 0]]
BRANCH = [[0, 0.35, 0], [0, 1.0, 0], [0, 1.65, 0], [0, 2.3, 0]]


def rot(deg):
    t = np.radians(deg)
    return np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1.0]])


def posed_t():
    """A T: the trunk turned, the branch (a linked child) turned about its joint and bent."""
    mesh = t_shape()
    doc = sdeform.Document(mesh)
    trunk = doc.add_handle("polyline", points=TRUNK)[0]
    branch = doc.add_handle("polyline", points=BRANCH)[0]
    doc.link((branch, 0), (trunk, 2))
    doc.rotate_joint(trunk, 0, rot(20))
    doc.rotate_joint(branch, 1, rot(-35))
    doc.positions
    return mesh, doc, trunk, branch


def terms_and_additions(doc):
    return list(doc.deformer._sum._terms), list(doc.deformer._sum._additions)  # noqa: SLF001 (the same package's tests)


def test_the_compiled_pass_equals_the_numpy_pass_to_the_bit():
    pytest.importorskip("numba")
    mesh, doc, _, _ = posed_t()
    terms, additions = terms_and_additions(doc)
    # the two curves' own terms, then the trunk's share on the branch's joint seam
    assert [t.curve_id for t in terms] == [1, 2, 1] and any(t.support.weights is not None for t in terms)
    compiled = PoseSum(mesh.vertices, compiled=True).positions(terms, additions)
    reference = PoseSum(mesh.vertices, compiled=False).positions(terms, additions)
    assert np.array_equal(compiled, reference)
    assert np.array_equal(compiled, doc.positions)


def test_adding_by_the_slot_map_equals_adding_by_the_vertex_list():
    """A support over most of the mesh is added by walking its slot map (no (m,) vertex and row lists):
    the same additions, so the same bits, compiled or not, turned or not."""
    pytest.importorskip("numba")
    from sdeform.posesum import add_own, add_own_at_slots, displacement
    mesh, doc, _, _ = posed_t()
    term = terms_and_additions(doc)[0][0]
    n = mesh.n_vertices
    own = displacement(term.support, term.delta)[0]
    base = np.random.default_rng(0).normal(size=(n, 3))
    for turn in (None, rot(33)):
        expected = base.copy()
        add_own(expected, *term.support.vertex_order(n), own, turn, compiled=False)
        assert not np.array_equal(expected, base)
        for compiled in (True, False):
            out = base.copy()
            add_own_at_slots(out, term.support.slot_map(n), own, turn, compiled=compiled)
            assert np.array_equal(out, expected)


@pytest.mark.parametrize("coordinate", [0, 1, 2])
@pytest.mark.parametrize("bad", [np.inf, np.nan, 3e38])
def test_both_passes_tell_a_non_finite_displacement(bad, coordinate):
    """The sum's finiteness comes from each own displacement's flag (docs/reliability.md): an infinite
    or NaN matrix change, and a finite one whose products overflow float32, are flagged, in any one
    coordinate; the rest not."""
    pytest.importorskip("numba")
    from sdeform.posesum import displacement
    _, doc, _, _ = posed_t()
    term = terms_and_additions(doc)[0][0]
    for compiled in (True, False):
        own, finite = displacement(term.support, term.delta, compiled=compiled)
        assert finite and np.isfinite(own).all()
        delta = term.delta.copy()
        group = term.support.groups[term.support.groups.size // 2]  # a group the support has rows of
        delta[group, :3, coordinate] = bad  # 3e38 (1 + beta + gamma) overflows float32 where beta + gamma > 0.14
        with np.errstate(over="ignore", invalid="ignore"):
            own, finite = displacement(term.support, delta, compiled=compiled)
        assert not np.isfinite(own).all() and not finite


def test_one_and_two_threads_give_the_same_bits(monkeypatch):
    """Every pass cut into pieces of 64 rows, run on one thread and shared with a helper: the same
    bits, for a full pass and for a child's partial one."""
    pytest.importorskip("numba")
    from sdeform import threads
    monkeypatch.setattr(threads, "MIN_PIECE", 64)
    mesh, doc, trunk, branch = posed_t()
    terms, additions = terms_and_additions(doc)
    before = threads.count()
    results = []
    try:
        for n in (1, 2):
            threads.set_count(n)
            pose_sum = PoseSum(mesh.vertices, compiled=True)
            full = np.array(pose_sum.positions(terms, additions))
            doc.rotate_joint(branch, 0, rot(15))
            partial = np.array(pose_sum.positions(*terms_and_additions(doc)))
            doc.undo()
            results.append((full, partial))
            if n == 2:
                cut = len(threads.bounds(mesh.n_vertices)) > 1
    finally:
        threads.set_count(before)
    assert cut  # the passes were cut into pieces
    assert np.array_equal(results[0][0], results[1][0]) and np.array_equal(results[0][1], results[1][1])
    assert not np.array_equal(results[0][0], results[0][1])


def test_a_childs_drag_updates_only_its_vertices_and_equals_a_full_pass():
    mesh, doc, trunk, branch = posed_t()
    support = doc.deformer._setups[branch].support[2]  # noqa: SLF001
    assert 0 < support.vertices.size < mesh.n_vertices / 2  # the child's weights vanish on the trunk
    before = np.array(doc.positions)
    for i in range(6):  # a drag: partial updates, the parent's term unchanged
        doc.rotate_joint(branch, 2, rot(4 if i % 2 else -7), drag="bend")
        after = doc.positions
    # the trunk's term and its share on the joint seam do not change: nothing outside the child moves
    still = np.setdiff1d(np.arange(mesh.n_vertices), support.vertices)
    assert np.array_equal(after[still], before[still])
    fresh = sdeform.Document(mesh)
    fresh.restore(doc.state)
    assert np.array_equal(fresh.positions, after)
    doc.undo()
    assert np.array_equal(doc.positions, before)


def test_a_parents_drag_after_a_childs_equals_a_full_pass():
    mesh, doc, trunk, branch = posed_t()
    doc.rotate_joint(branch, 1, rot(10), drag="a")
    doc.positions
    doc.rotate_joint(trunk, 0, rot(5), drag="b")
    fresh = sdeform.Document(mesh)
    fresh.restore(doc.state)
    assert np.array_equal(fresh.positions, doc.positions)


def test_the_support_is_where_weights_and_influence_do_not_vanish():
    mesh, doc, _, branch = posed_t()
    binding = doc.deformer.binding(branch)
    weights = doc.deformer.blend(branch).weights
    support = restrict(binding, weights, None)
    groups = binding.groups[binding.inverse]
    expected = np.flatnonzero((weights != 0) & (groups != binding.identity_group))
    assert np.array_equal(np.sort(support.vertices), expected)
    assert np.array_equal(support.features.T, binding.features[binding.inverse[support.vertices]])
    assert np.array_equal(support.groups, binding.groups[binding.inverse[support.vertices]])
    everywhere = restrict(binding, None, None)
    assert everywhere.weights is None and everywhere.vertices.size == np.count_nonzero(
        groups != binding.identity_group)


def test_a_result_still_held_is_never_written_again():
    """The sum reuses the memory of an earlier result only when nothing else holds it: every result
    a caller kept keeps its values through later drags, and one let go is reused."""
    mesh, doc, trunk, branch = posed_t()
    kept, copies = [], []
    for k in range(6):
        doc.rotate_joint(trunk if k % 2 else branch, 1, rot(3 + k))
        kept.append(doc.positions)
        copies.append(np.array(doc.positions))
        assert not kept[-1].flags.writeable
    for held, copy in zip(kept, copies):
        assert np.array_equal(held, copy)
    assert len({id(a) for a in kept}) == len(kept)
    view = doc.positions[:5]  # a view holds its base
    before = np.array(view)
    doc.rotate_joint(trunk, 1, rot(4))
    doc.rotate_joint(trunk, 1, rot(4))
    assert np.array_equal(view, before)
    kept.clear()
    del view
    addresses = set()
    for k in range(4):
        doc.rotate_joint(trunk, 1, rot(2))
        addresses.add(doc.positions.__array_interface__["data"][0])
    assert len(addresses) <= 2


def test_drags_of_a_child_and_its_parent_in_turn_equal_full_passes():
    """Partial passes one after another (each result written into the memory of the one before the
    last, brought up to date where the last one changed) give a full pass's bits at every step."""
    mesh, doc, trunk, branch = posed_t()
    for k in range(8):
        cid, index = [(branch, 0), (branch, 0), (branch, 1), (trunk, 1)][k % 4]
        doc.rotate_joint(cid, index, rot(4 - k))
        got = np.array(doc.positions)
        terms, additions = terms_and_additions(doc)
        assert np.array_equal(got, PoseSum(mesh.vertices).positions(terms, additions)), k


def test_merged_terms_add_what_term_by_term_adds_to_the_bit(monkeypatch):
    """The terms after a full pass's first are added in one pass over their rows merged by vertex
    (``Merged``): the same bits as adding them term after term, turned or not, on one thread or two
    (pieces cut between vertices), and again after one term's own displacement changes."""
    pytest.importorskip("numba")
    from sdeform import threads
    from sdeform.posesum import Merged, Support, add_merged, add_own
    monkeypatch.setattr(threads, "MIN_PIECE", 64)
    rng = np.random.default_rng(7)
    n = 3000

    def support(m):
        vertices = rng.choice(n, size=m, replace=False)  # in no particular order, as a binding's groups are
        return Support(vertices, np.zeros((7, m), np.float32), np.zeros(m, np.int32), np.zeros((0, 3), np.int64),
                       None, None)

    supports = tuple(support(m) for m in (2500, 900, 1700, 40))
    owns = [rng.normal(size=(s.vertices.size, 3)).astype(np.float32) for s in supports]
    turns = [rot(20), None, rot(-75) @ rot(10).T, rot(3)]
    base = rng.normal(size=(n, 3))
    merged = Merged.of(supports, n)
    vertex, term = merged.targets.astype(np.int64), merged.terms.astype(np.int64)
    assert np.all(np.diff(vertex * len(supports) + term) > 0)  # by vertex, then in the terms' order
    before = threads.count()
    try:
        for change in range(2):
            if change:
                owns[2] = rng.normal(size=owns[2].shape).astype(np.float32)  # one term's own changed
            expected = base.copy()
            for s, own, turn in zip(supports, owns, turns):
                add_own(expected, *s.vertex_order(n), own, turn, compiled=False)
            for count in (1, 2):
                threads.set_count(count)
                pieces = merged.pieces()
                assert all(merged.targets[a - 1] != merged.targets[a] for a, _ in pieces[1:])
                assert (len(pieces) > 1) == (count == 2)
                out = base.copy()
                add_merged(out, merged, owns, turns, compiled=True)
                assert np.array_equal(out, expected)
                out = base.copy()
                add_merged(out, merged, owns, turns, compiled=False)
                assert np.array_equal(out, expected)
    finally:
        threads.set_count(before)


@pytest.mark.parametrize("bad", [np.nan, np.inf, 1e101])
def test_a_turn_that_is_not_finite_or_too_large_makes_the_sum_not_finite(bad):
    """The sum's finiteness is known from its inputs: a child's turn with a NaN, an infinity or an
    entry past ``TURN_LIMIT`` anywhere in it (not only first) makes the sum say it is not finite."""
    from dataclasses import replace
    mesh, doc, _, _ = posed_t()
    terms, additions = terms_and_additions(doc)
    child = next(i for i, t in enumerate(terms) if t.turn is not None)
    pose_sum = PoseSum(mesh.vertices)
    pose_sum.positions(terms, additions)
    assert pose_sum.finite
    turn = terms[child].turn.copy()
    turn[1, 2] = bad
    pose_sum.positions(terms[:child] + [replace(terms[child], turn=turn)] + terms[child + 1:], additions)
    assert not pose_sum.finite


def test_a_full_pass_with_wide_and_narrow_terms_equals_the_numpy_pass():
    """After the first term, runs of terms over less than half the mesh are merged and a term over
    more is added by its slot map: in the terms' order, so the same bits as term by term."""
    pytest.importorskip("numba")
    mesh, doc, _, _ = posed_t()
    trunk, branch, seam = terms_and_additions(doc)[0]
    n = mesh.n_vertices
    assert 2 * trunk.support.vertices.size > n and 2 * branch.support.vertices.size <= n
    terms = [trunk, seam, trunk, branch, seam]  # merged [seam], the trunk by its slots, merged [branch, seam]
    compiled = PoseSum(mesh.vertices, compiled=True)
    positions = compiled.positions(terms, [])
    assert len(compiled._merged) == 2  # noqa: SLF001
    assert np.array_equal(positions, PoseSum(mesh.vertices, compiled=False).positions(terms, []))


def test_terms_move_the_same_only_with_turns_of_the_same_bits():
    """A partial update keeps a term whose delta and turn are the same bits: a turn equal in value
    but with a zero of the other sign is a new motion (its products' zeros change sign)."""
    from dataclasses import replace
    _, doc, _, _ = posed_t()
    child = next(t for t in terms_and_additions(doc)[0] if t.turn is not None)
    turn = child.turn.copy()
    turn[0, 2] = 0.0
    same, signed = turn.copy(), turn.copy()
    signed[0, 2] = -0.0
    a = replace(child, turn=turn)
    assert a.same_motion(replace(child, turn=same)) and not a.same_motion(replace(child, turn=signed))
    assert not a.same_motion(replace(child, turn=None)) and not a.same_motion(replace(child, delta=child.delta.copy()))
