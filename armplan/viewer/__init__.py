"""Meshcat views of plans: scenes, standalone HTML pages and a loopback meshcat server.

:mod:`armplan.viewer.scene` draws a robot, its world, the goal, the tool path and the animated
motion (and exports the scene as a page that plays from ``file://``);
:mod:`armplan.viewer.meshcat_server` runs a meshcat server of armplan's own, bound to 127.0.0.1
only; :mod:`armplan.viewer.scene_pages` keeps
pages, each at an address of its own on 127.0.0.1, until they expire; their errors derive from
:class:`viewer.errors.ViewerError`. It builds on
:mod:`planners` and :mod:`robots` alone.
"""
