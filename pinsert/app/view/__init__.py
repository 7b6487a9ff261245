"""``pinsert view``: a run viewer in the browser (the tree, the timeline, the camera, the signals).

:mod:`pinsert.app.view.index` indexes a tick log (and the run directory around it) so that a
view of any tick is read without loading the whole log; :mod:`pinsert.app.view.server` serves
the page in ``static/`` and the index's answers as JSON on loopback.
"""
