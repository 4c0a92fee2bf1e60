"""Scripted demonstrators that act only through the shared environment's `step(action)`."""

from polybot.experts.scripted import ScriptedExpert, Waypoint, collect_episode, plan_for

__all__ = ["ScriptedExpert", "Waypoint", "collect_episode", "plan_for"]
