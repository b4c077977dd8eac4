"""What a person sees: the Meshcat scene and HTML, snapshots, plots and terminal progress.

Viewers of a trajectory: ``html_page`` (:func:`record_html`, a standalone page), ``live``
(:func:`play_live` in a running Meshcat) and ``snapshots`` (:func:`snapshot_pngs`, VTK images).
They share ``scene`` (the viewers' own copy of the system), ``camera`` (views and framing) and
``contact_surfaces`` (each knot's contact surfaces, coloured by pressure). ``plots`` makes
figures from results; ``progress`` prints the solver's iterations.
"""
