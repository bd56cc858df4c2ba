"""Depth from the array (beyond the papers: the array is a light field): the plane-sweep baseline."""
