import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from secenv.geometry import ConvexPolygon, contains, signed_distance
from secenv.sim import clip_command, move
from tests.strategies import convex_polygons, point

BOUNDS = np.array([[-6.0, -6.0], [6.0, 6.0]])


def test_speed_limit_applies_to_the_box_corner():
    u = np.array([[1.0, 1.0], [0.3, 0.4], [-2.0, 0.0]])
    c = clip_command(u)
    assert np.allclose(np.linalg.norm(c, axis=1), [1.0, 0.5, 1.0])
    assert np.allclose(c[1], u[1])  # short commands pass unchanged
    new, blocked = move(np.zeros((3, 2)), u, 0.5, BOUNDS, [])
    assert np.allclose(np.linalg.norm(new, axis=1), [0.5, 0.25, 0.5]) and not blocked.any()


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_commands_are_rejected(bad):
    with pytest.raises(ValueError, match="non-finite velocity command at index"):
        clip_command(np.array([[0.0, 0.0], [bad, 0.0]]))


def test_bounds_clip():
    new, _ = move(np.array([[5.9, 0.0]]), np.array([[1.0, 0.0]]), 0.5, BOUNDS, [])
    assert np.allclose(new, [[6.0, 0.0]])


def test_obstacle_blocks_and_robot_can_leave_again():
    wall = ConvexPolygon.from_vertices("wall", [[1, -1], [1.2, -1], [1.2, 1], [1, 1]])
    pos = np.array([[0.8, 0.0]])
    new, blocked = move(pos, np.array([[1.0, 0.0]]), 0.5, BOUNDS, [wall])
    assert blocked[0] and new[0, 0] < 1.0 and new[0, 0] > 1.0 - 1e-5
    back, blocked = move(new, np.array([[-1.0, 0.0]]), 0.5, BOUNDS, [wall])
    assert not blocked[0] and back[0, 0] == pytest.approx(new[0, 0] - 0.5)


@settings(max_examples=80, deadline=None)
@given(
    convex_polygons(),
    st.lists(point, min_size=1, max_size=8),
    st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3)), min_size=8, max_size=8),
)
def test_swept_segments_never_cross_an_obstacle(poly, starts, cmds):
    obs = ConvexPolygon("o", poly)
    pos = np.array(starts)
    pos = pos[~contains(poly, pos, tol=1e-6)]
    if not len(pos):
        return
    for c in cmds:
        u = np.broadcast_to(np.array(c), pos.shape)
        new, _ = move(pos, u, 0.7, BOUNDS, [obs])
        hit, _ = obs.segment_hits(pos, new)
        assert not hit.any()
        assert np.all(signed_distance(poly, new) > 0)
        assert np.all(np.linalg.norm(new - pos, axis=1) <= 0.7 + 1e-12)
        pos = new
