"""core.scene: outlines of areas and the collections of the last steps."""
import numpy as np
import pytest

from sfda_ros.core.dc import named_dc
from sfda_ros.core.scene import collected_cells, CollectionTrail, outline_segments


def test_the_outline_of_one_cell_is_its_four_edges_with_inward_normals():
    area = np.zeros((3, 3), bool)
    area[1, 1] = True
    segments, inward = outline_segments(area)
    edges = {tuple(map(tuple, s)) for s in segments}
    assert edges == {((1, 1), (1, 2)), ((2, 1), (2, 2)), ((1, 1), (2, 1)), ((1, 2), (2, 2))}
    centre = np.array([1.5, 1.5])
    for segment, normal in zip(segments, inward):        # each normal points at the cell
        middle = segment.mean(axis=0)
        assert np.dot(centre - middle, normal) > 0


def test_the_outline_of_a_half_is_its_perimeter_and_the_entire_map_its_border():
    half = named_dc('lower', (49, 25))
    segments, _ = outline_segments(half)
    rows = int(half[0].sum())                            # cells per column in the half
    assert len(segments) == 2 * (49 + rows)              # unit edges of a 49 x rows box
    border, _ = outline_segments(np.ones((4, 3), bool))
    assert len(border) == 2 * (4 + 3)
    assert len(outline_segments(np.zeros((4, 3), bool))[0]) == 0


def test_a_collection_is_an_object_gone_where_an_agent_now_stands():
    before = np.zeros((5, 5), bool)
    before[1, 1] = before[3, 3] = True
    after = np.zeros((5, 5), bool)
    after[3, 3] = after[0, 4] = True                     # (1, 1) collected, one respawned
    positions = np.array([[1, 1], [2, 2]])
    assert collected_cells(before, after, positions).tolist() == [[1, 1]]
    assert collected_cells(before, before, np.zeros((0, 2), int)).shape == (0, 2)


def test_the_trail_keeps_the_last_steps_with_their_age():
    trail = CollectionTrail(steps=2)
    assert trail.cells()[0].shape == (0, 2)
    trail.add([[1, 1]])
    trail.add(np.zeros((0, 2), int))
    trail.add([[2, 2], [3, 3]])                          # the first step has aged out
    cells, ages = trail.cells()
    assert cells.tolist() == [[2, 2], [3, 3]] and ages.tolist() == [0, 0]
    trail.add([[4, 4]])
    cells, ages = trail.cells()
    assert cells.tolist() == [[2, 2], [3, 3], [4, 4]] and ages.tolist() == [1, 1, 0]
    with pytest.raises(ValueError, match='trail steps'):
        CollectionTrail(0)
