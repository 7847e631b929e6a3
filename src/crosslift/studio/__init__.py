"""``crosslift studio``: a local web app to draw guidance strokes over the views, solve, and see
the quads (server: :mod:`crosslift.studio.server`; state and jobs: :mod:`.session`,
:mod:`.worker`; strokes document and rasterizer: :mod:`.strokes`; the page: ``static/``)."""
