"""Scenes: workcells, task objects, cameras and rendering."""
