"""Planning (pure): the voxel world, D*+ costs, searches, cost matrix, assignment, paths."""
