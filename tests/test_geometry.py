import numpy as np
import pytest

from artuv_bench.geometry import folded_faces, orientation, signed_areas_2d, triangle_areas_3d
from artuv_bench.overlap import overlap_area, overlapping_pairs
from artuv_bench.shapes import grid


def test_areas():
    V = np.array([[0, 0, 0], [2, 0, 0], [0, 3, 0]], float)
    assert triangle_areas_3d(V, np.array([[0, 1, 2]])) == pytest.approx([3.0])
    UV = V[:, :2]
    assert signed_areas_2d(UV, np.array([[0, 1, 2], [0, 2, 1]])) == pytest.approx([3.0, -3.0])


def test_two_triangles_with_known_overlap_area():
    # right triangles (0,0),(2,0),(0,2) and (1,0),(3,0),(1,2): overlap is (1,0),(2,0),(1,1): area 0.5
    UV = np.array([[0, 0], [2, 0], [0, 2], [1, 0], [3, 0], [1, 2]], float)
    F = np.array([[0, 1, 2], [3, 4, 5]])
    i, j, area = overlapping_pairs(UV, F)
    assert i.tolist() == [0] and j.tolist() == [1]
    assert area == pytest.approx([0.5])
    assert overlap_area(UV, F) == pytest.approx(0.5)


def test_touching_edges_and_vertices_are_not_overlap():
    P, F = grid(5)
    assert len(overlapping_pairs(P, F)[0]) == 0
    UV = np.array([[0, 0], [1, 0], [0, 1], [1, 0], [2, 0], [1, 1]], float)  # share one vertex
    assert len(overlapping_pairs(UV, np.array([[0, 1, 2], [3, 4, 5]]))[0]) == 0


def test_overlap_between_groups_only():
    UV = np.array([[0, 0], [2, 0], [0, 2], [1, 0], [3, 0], [1, 2]], float)
    F = np.array([[0, 1, 2], [3, 4, 5]])
    assert len(overlapping_pairs(UV, F, group=np.array([7, 7]))[0]) == 0
    assert len(overlapping_pairs(UV, F, group=np.array([7, 8]))[0]) == 1


def test_fold_is_found_and_mirroring_is_not_a_fold():
    P, F = grid(3)
    assert not folded_faces(P, F).any()
    assert not folded_faces(P * [-1, 1], F).any()  # a mirrored chart: all clockwise
    assert orientation(P, F) == 1 and orientation(P * [-1, 1], F) == -1
    Q = P.copy()
    centre = 5  # interior vertex (1,1) of the 4x4 grid, pushed beyond its neighbours
    Q[centre] = [1.2, 1.2]
    folded = folded_faces(Q, F)
    assert folded.any() and folded.sum() < len(F) / 2
    assert len(overlapping_pairs(Q, F)[0]) > 0
