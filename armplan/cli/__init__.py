"""The ``armplan`` command line and the demo.

``armplan demo|serve|plan|sweep|view|figures`` (:func:`armplan.cli.main.main`): the one package that
puts the service, its clients, the viewer and the figures together.
"""
